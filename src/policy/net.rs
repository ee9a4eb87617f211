//! The policy network of Section III-C (Fig. 3): encoder(F_t) -> 256, D_t -> 32, C_t -> 32,
//! HA_t -> 32, concatenated 352 -> 128 -> 7 (one value per action: logits for behaviour
//! cloning, Q-values for DQN); and the action predictor, encoder(F_t) and encoder(F_{t+1})
//! concatenated 512 -> 128 -> 7 (L_P of Eq. 1, training only). With L levels the encoder gives
//! 256 L values (one branch per level), so the head reads 256 L + 96 and the predictor 512 L.
//! On a space with brightness levels (Virtual Park) both heads have 9 outputs, HA_t is 3 x 9
//! and C_t has the brightness one-hot too.

use super::encoder::Encoder;
use crate::grid::ViewGrid;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Width of the D_t, C_t and HA_t embeddings.
pub const EMBED: usize = 32;
/// Width of the hidden layer of both heads.
pub const HIDDEN: usize = 128;
/// Actions in the history HA_t.
pub const HISTORY: usize = 3;

/// The inputs of a batch, as tensors on one device.
#[derive(Debug, Clone)]
pub struct PolicyInput {
    /// F_t, one `[b, c_l, h_l, w_l]` map per level, shallowest (P3) first.
    pub features: Vec<Tensor<4>>,
    /// D_t, `[b, 100]`.
    pub boxes: Tensor<2>,
    /// C_t, one-hot view, scale (and brightness), `[b, ViewGrid::camera_values]`.
    pub camera: Tensor<2>,
    /// HA_t, three one-hot actions (zeros before the episode's first move), `[b, 3 n_actions]`.
    pub history: Tensor<2>,
}

/// The heads: D_t, C_t and HA_t embeddings, the 352 -> 128 -> n_actions head and the action predictor.
#[derive(Module, Debug)]
pub struct PolicyHeads {
    fc_boxes: Linear,
    fc_camera: Linear,
    fc_history: Linear,
    fc_hidden: Linear,
    fc_out: Linear,
    pred_hidden: Linear,
    pred_out: Linear,
}

impl PolicyHeads {
    /// Fresh heads for an encoder output of `emb` values, `box_values` values of D_t, a camera
    /// one-hot of `camera_values` and `n_actions` actions.
    pub fn new(emb: usize, box_values: usize, camera_values: usize, n_actions: usize, device: &Device) -> Self {
        let n = n_actions;
        Self {
            fc_boxes: LinearConfig::new(box_values, EMBED).init(device),
            fc_camera: LinearConfig::new(camera_values, EMBED).init(device),
            fc_history: LinearConfig::new(HISTORY * n, EMBED).init(device),
            fc_hidden: LinearConfig::new(emb + 3 * EMBED, HIDDEN).init(device),
            fc_out: LinearConfig::new(HIDDEN, n).init(device),
            pred_hidden: LinearConfig::new(2 * emb, HIDDEN).init(device),
            pred_out: LinearConfig::new(HIDDEN, n).init(device),
        }
    }

    /// The head on an encoded F_t (the input's `features` are not read).
    ///
    /// # Shapes
    /// encoded `[b, 256 L]` + the other inputs -> `[b, n_actions]`
    pub fn forward(&self, encoded: Tensor<2>, input: &PolicyInput) -> Tensor<2> {
        let d = relu(self.fc_boxes.forward(input.boxes.clone()));
        let c = relu(self.fc_camera.forward(input.camera.clone()));
        let h = relu(self.fc_history.forward(input.history.clone()));
        let x = Tensor::cat(vec![encoded, d, c, h], 1); // [b, 256 L + 96]
        self.fc_out.forward(relu(self.fc_hidden.forward(x)))
    }

    /// The action predictor on encoded F_t and F_{t+1}.
    ///
    /// # Shapes
    /// `[b, 256 L]`, `[b, 256 L]` -> `[b, n_actions]`
    pub fn predict_action(&self, now: Tensor<2>, next: Tensor<2>) -> Tensor<2> {
        self.pred_out.forward(relu(self.pred_hidden.forward(Tensor::cat(vec![now, next], 1))))
    }
}

/// The policy with its action predictor.
#[derive(Module, Debug)]
pub struct Policy {
    encoder: Encoder,
    heads: PolicyHeads,
}

impl Policy {
    /// A fresh policy for F_t made of levels of `level_channels` channels each, `box_values`
    /// values of D_t, a camera one-hot of `camera_values` and `n_actions` actions.
    pub fn new(
        level_channels: &[usize],
        box_values: usize,
        camera_values: usize,
        n_actions: usize,
        device: &Device,
    ) -> Self {
        let encoder = Encoder::new(level_channels, device);
        let heads = PolicyHeads::new(encoder.width(), box_values, camera_values, n_actions, device);
        Self { encoder, heads }
    }

    /// [`Policy::new`] for the camera input and the actions of `grid`.
    pub fn for_grid(level_channels: &[usize], box_values: usize, grid: &ViewGrid, device: &Device) -> Self {
        Self::new(level_channels, box_values, grid.camera_values(), grid.n_actions(), device)
    }

    /// Width of encoder(F_t): 256 per level.
    pub fn embedding_width(&self) -> usize {
        self.encoder.width()
    }

    /// A policy from an encoder and heads.
    pub fn from_parts(encoder: Encoder, heads: PolicyHeads) -> Self {
        Self { encoder, heads }
    }

    /// The encoder and the heads.
    pub fn into_parts(self) -> (Encoder, PolicyHeads) {
        (self.encoder, self.heads)
    }

    /// # Shapes
    /// `[b, c_l, h_l, w_l]` per level -> `[b, 256 L]`
    pub fn encode(&self, features: Vec<Tensor<4>>) -> Tensor<2> {
        self.encoder.forward(features)
    }

    /// The head on an already encoded F_t.
    ///
    /// # Shapes
    /// encoded `[b, 256 L]` + the other inputs -> `[b, n_actions]`
    pub fn head(&self, encoded: Tensor<2>, input: &PolicyInput) -> Tensor<2> {
        self.heads.forward(encoded, input)
    }

    /// # Shapes
    /// `input` of batch b -> `[b, n_actions]`
    pub fn forward(&self, input: &PolicyInput) -> Tensor<2> {
        self.head(self.encode(input.features.clone()), input)
    }

    /// The action predictor on encoded F_t and F_{t+1}.
    ///
    /// # Shapes
    /// `[b, 256 L]`, `[b, 256 L]` -> `[b, n_actions]`
    pub fn predict_action(&self, now: Tensor<2>, next: Tensor<2>) -> Tensor<2> {
        self.heads.predict_action(now, next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::{BackendKind, device};
    use crate::grid::Action;
    use burn::tensor::Distribution;

    #[test]
    fn shapes_of_the_encoder_the_head_and_the_predictor() {
        let _rng = crate::backend::rng_lock();
        let dev = device(BackendKind::Flex, 1);
        let p = Policy::new(&[64], 100, 29, Action::COUNT, &dev);
        let b = 3;
        let input = PolicyInput {
            features: vec![Tensor::random([b, 64, 16, 20], Distribution::Normal(0.0, 1.0), &dev)],
            boxes: Tensor::zeros([b, 100], &dev),
            camera: Tensor::zeros([b, 29], &dev),
            history: Tensor::zeros([b, HISTORY * Action::COUNT], &dev),
        };
        let enc = p.encode(input.features.clone());
        assert_eq!(enc.dims(), [b, 256]);
        assert_eq!(p.forward(&input).dims(), [b, Action::COUNT]);
        assert_eq!(p.predict_action(enc.clone(), enc).dims(), [b, Action::COUNT]);
        // The head: 256 + 3 x 32 = 352 -> 128 -> 7; the predictor 512 -> 128 -> 7.
        assert_eq!(p.heads.fc_hidden.weight.val().dims(), [352, HIDDEN]);
        assert_eq!(p.heads.fc_out.weight.val().dims(), [HIDDEN, 7]);
        assert_eq!(p.heads.pred_hidden.weight.val().dims(), [512, HIDDEN]);
        // Five levels and the quarter-hemisphere camera (10 + 5): a branch per level, 5 x 256
        // values, a head of 1280 + 96; the levels at their own sizes (P3 to P7 of a 128 x 160
        // image, down to 1 x 2) or all at P3's.
        let p5 = Policy::new(&[64; 5], 100, 15, Action::COUNT, &dev);
        assert_eq!(p5.embedding_width(), 1280);
        let own: Vec<Tensor<4>> = [(16, 20), (8, 10), (4, 5), (2, 3), (1, 2)]
            .map(|(h, w)| Tensor::random([2, 64, h, w], Distribution::Normal(0.0, 1.0), &dev))
            .into();
        assert_eq!(p5.encode(own).dims(), [2, 1280]);
        let resized: Vec<Tensor<4>> =
            (0..5).map(|_| Tensor::random([2, 64, 16, 20], Distribution::Normal(0.0, 1.0), &dev)).collect();
        assert_eq!(p5.encode(resized).dims(), [2, 1280]);
        assert_eq!(p5.heads.fc_hidden.weight.val().dims(), [1280 + 96, HIDDEN]);
        assert_eq!(p5.heads.pred_hidden.weight.val().dims(), [2560, HIDDEN]);
        // Virtual Park's space: C_t 10 + 5 + 5, HA_t 3 x 9, nine outputs from both heads.
        let vp = ViewGrid::virtual_park();
        let p9 = Policy::for_grid(&[64], 100, &vp, &dev);
        let input = PolicyInput {
            features: vec![Tensor::random([b, 64, 16, 20], Distribution::Normal(0.0, 1.0), &dev)],
            boxes: Tensor::zeros([b, 100], &dev),
            camera: Tensor::zeros([b, 20], &dev),
            history: Tensor::zeros([b, HISTORY * 9], &dev),
        };
        let enc = p9.encode(input.features.clone());
        assert_eq!(p9.forward(&input).dims(), [b, 9]);
        assert_eq!(p9.predict_action(enc.clone(), enc).dims(), [b, 9]);
        assert_eq!(p9.heads.fc_camera.weight.val().dims(), [20, EMBED]);
    }

    #[test]
    fn each_level_has_its_own_branch() {
        let _rng = crate::backend::rng_lock();
        let dev = device(BackendKind::Flex, 1);
        let p = Policy::new(&[8, 4], 100, 29, Action::COUNT, &dev).valid();
        let a = Tensor::<4>::random([1, 8, 16, 16], Distribution::Normal(0.0, 1.0), &dev);
        let b = Tensor::<4>::random([1, 4, 16, 16], Distribution::Normal(0.0, 1.0), &dev);
        let b2 = Tensor::<4>::random([1, 4, 16, 16], Distribution::Normal(0.0, 1.0), &dev);
        let e1: Vec<f32> = p.encode(vec![a.clone(), b]).into_data().try_to_vec::<f32>().unwrap();
        let e2: Vec<f32> = p.encode(vec![a, b2]).into_data().try_to_vec::<f32>().unwrap();
        // Changing the second level's map leaves the first branch's 256 values as they were
        // and changes the second's.
        assert_eq!(e1[..256], e2[..256]);
        assert!(e1[256..].iter().zip(&e2[256..]).any(|(x, y)| (x - y).abs() > 1e-6));
    }

    #[test]
    fn the_first_branch_is_the_same_whatever_the_deeper_levels_size() {
        let _rng = crate::backend::rng_lock();
        let dev = device(BackendKind::Flex, 1);
        let p = Policy::new(&[4, 4], 100, 29, Action::COUNT, &dev).valid();
        let p3 = Tensor::<4>::random([1, 4, 16, 20], Distribution::Normal(0.0, 1.0), &dev);
        let p4 = Tensor::<4>::random([1, 4, 8, 10], Distribution::Normal(0.0, 1.0), &dev);
        let p7 = Tensor::<4>::random([1, 4, 1, 2], Distribution::Normal(0.0, 1.0), &dev);
        let e4: Vec<f32> = p.encode(vec![p3.clone(), p4]).into_data().try_to_vec::<f32>().unwrap();
        let e7: Vec<f32> = p.encode(vec![p3, p7]).into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(e4.len(), 512);
        assert!(e4.iter().chain(&e7).all(|v| v.is_finite()));
        assert_eq!(e4[..256], e7[..256]);
        assert!(e4[256..].iter().zip(&e7[256..]).any(|(x, y)| (x - y).abs() > 1e-6));
    }
}
