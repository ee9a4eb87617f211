//! An exponential moving average (EMA) of a module's weights, the detector's deployed weights
//! when `detector.ema_decay` is above 0 (as YOLOv5 and timm's `ModelEmaV2` keep one): after
//! every optimizer step, `shadow = d * shadow + (1 - d) * weights` over every float parameter
//! and BatchNorm running statistic, with the warm-up `d = min(decay, (1 + t) / (10 + t))` at
//! update `t`, so the first updates do not drag the random initialisation along.
//!
//! The shadow is a list of flat tensors in the module's visiting order (the order in which
//! `Module::visit` and `Module::map` walk the fields, the same for two modules of one
//! structure); [`WeightEma::apply`] writes it into a copy of the live module.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::Tensor;

/// The moving average of a module's float tensors.
#[derive(Debug, Clone)]
pub struct WeightEma {
    decay: f64,
    updates: usize,
    shadow: Vec<Tensor<1>>,
}

/// Collects a module's float tensors, flattened, in visiting order.
struct Flatten(Vec<Tensor<1>>);

impl ModuleVisitor for Flatten {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.push(param.val().flatten(0, D - 1));
    }
}

/// Blends a module's float tensors into the shadow: `shadow = d * shadow + (1 - d) * x`.
struct Blend<'a> {
    shadow: &'a mut [Tensor<1>],
    next: usize,
    decay: f32,
}

impl ModuleVisitor for Blend<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let x = param.val().flatten(0, D - 1);
        let s = &mut self.shadow[self.next];
        *s = s.clone() * self.decay + x * (1.0 - self.decay);
        self.next += 1;
    }
}

/// Replaces a module's float tensors by the shadow's, reshaped.
struct Write<'a> {
    shadow: &'a [Tensor<1>],
    next: usize,
}

impl ModuleMapper for Write<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let flat = self.shadow[self.next].clone();
        self.next += 1;
        param.map(|t| flat.reshape(t.dims()))
    }
}

impl WeightEma {
    /// An empty average with the given decay (in (0, 1)).
    pub fn new(decay: f64) -> Self {
        Self { decay, updates: 0, shadow: Vec::new() }
    }

    /// Updates seen so far.
    pub fn updates(&self) -> usize {
        self.updates
    }

    /// The decay of update `t` (0-based): `min(decay, (1 + t) / (10 + t))`.
    pub fn decay_at(&self, t: usize) -> f64 {
        self.decay.min((1.0 + t as f64) / (10.0 + t as f64))
    }

    /// Folds `module`'s current weights into the average (the first call copies them). Pass a
    /// module without autodiff (`valid()`), so the shadow holds no graph.
    pub fn update<M: Module>(&mut self, module: &M) {
        if self.shadow.is_empty() {
            let mut f = Flatten(Vec::new());
            module.visit(&mut f);
            self.shadow = f.0;
        } else {
            let decay = self.decay_at(self.updates) as f32;
            let mut blend = Blend { shadow: &mut self.shadow, next: 0, decay };
            module.visit(&mut blend);
            assert_eq!(blend.next, self.shadow.len(), "WeightEma::update: a module of another structure");
        }
        self.updates += 1;
    }

    /// Starts the average from `module`'s weights as if `updates` updates had been made (a
    /// resumed run continues from its saved average).
    pub fn resume<M: Module>(&mut self, module: &M, updates: usize) {
        let mut f = Flatten(Vec::new());
        module.visit(&mut f);
        self.shadow = f.0;
        self.updates = updates;
    }

    /// `module` with the averaged weights written in (unchanged before the first update).
    /// Pass an independent copy (`valid()`): BatchNorm running statistics are shared between
    /// clones, and this overwrites them.
    pub fn apply<M: Module>(&self, module: M) -> M {
        if self.shadow.is_empty() {
            return module;
        }
        let mut write = Write { shadow: &self.shadow, next: 0 };
        let out = module.map(&mut write);
        assert_eq!(write.next, self.shadow.len(), "WeightEma::apply: a module of another structure");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{BatchNormConfig, Linear, LinearConfig};
    use burn::tensor::{Device, TensorData};

    fn device() -> Device {
        Device::flex()
    }

    fn weights(l: &Linear) -> Vec<f32> {
        l.weight.val().into_data().try_to_vec::<f32>().unwrap()
    }

    fn with_weights(l: &Linear, v: f32) -> Linear {
        let mut out = l.clone();
        out.weight = out.weight.map(|t| t.zeros_like() + v);
        out
    }

    #[test]
    fn the_average_follows_the_warm_up_decay_by_hand() {
        let dev = device();
        let base = LinearConfig::new(2, 3).with_bias(false).init(&dev);
        let mut ema = WeightEma::new(0.9);
        ema.update(&with_weights(&base, 1.0)); // copied: 1
        ema.update(&with_weights(&base, 3.0)); // d = min(0.9, 2 / 11)
        let d1 = 2.0 / 11.0;
        let after_two = d1 * 1.0 + (1.0 - d1) * 3.0;
        let got = weights(&ema.apply(base.clone()));
        assert!(got.iter().all(|&w| (w as f64 - after_two).abs() < 1e-6), "{got:?} vs {after_two}");
        // Late updates use the configured decay.
        assert_eq!(ema.decay_at(1000), 0.9);
        assert_eq!(ema.updates(), 2);
    }

    #[test]
    fn apply_leaves_the_structure_and_covers_running_statistics() {
        let dev = device();
        let norm = BatchNormConfig::new(2).init(&dev);
        let mut ema = WeightEma::new(0.5);
        ema.update(&norm.valid());
        // The running mean starts at 0 and the variance at 1; set them in a copy and average.
        let mut moved = norm.valid();
        moved.running_mean = burn::module::RunningState::new(Tensor::from_data(TensorData::from([2.0f32, 4.0]), &dev));
        ema.update(&moved);
        let out = ema.apply(norm.valid());
        let mean: Vec<f32> = out.running_mean.value().into_data().try_to_vec().unwrap();
        // d = min(0.5, 2 / 11) on the second update.
        let d = 2.0f32 / 11.0;
        assert!((mean[0] - (1.0 - d) * 2.0).abs() < 1e-6 && (mean[1] - (1.0 - d) * 4.0).abs() < 1e-6, "{mean:?}");
        let gamma: Vec<f32> = out.gamma.val().into_data().try_to_vec().unwrap();
        assert_eq!(gamma, vec![1.0, 1.0]);
    }

    #[test]
    fn resuming_from_the_applied_average_continues_as_if_uninterrupted() {
        let dev = device();
        let base = LinearConfig::new(3, 2).init(&dev);
        let steps: Vec<Linear> = (1..=4).map(|i| with_weights(&base, i as f32)).collect();
        let mut whole = WeightEma::new(0.8);
        steps.iter().for_each(|m| whole.update(m));
        let mut first = WeightEma::new(0.8);
        steps[..2].iter().for_each(|m| first.update(m));
        let saved = first.apply(base.clone());
        let mut resumed = WeightEma::new(0.8);
        resumed.resume(&saved, first.updates());
        steps[2..].iter().for_each(|m| resumed.update(m));
        assert_eq!(resumed.updates(), 4);
        let (a, b) = (weights(&whole.apply(base.clone())), weights(&resumed.apply(base)));
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6), "{a:?} vs {b:?}");
    }

    #[test]
    fn before_any_update_apply_is_the_identity() {
        let dev = device();
        let base = LinearConfig::new(2, 2).init(&dev);
        let out = WeightEma::new(0.99).apply(base.clone());
        assert_eq!(weights(&out), weights(&base));
    }
}
