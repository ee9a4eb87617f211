//! The policy's inputs in plain Rust (Section III-C): F_t from the cache (the N shallowest
//! levels, one map each, at its own size or resized to the shallowest level's by nearest
//! neighbour: `policy.deeper_levels`), D_t, C_t as one-hot view, scale and (on a space with
//! brightness levels) brightness, HA_t as the last three actions one-hot, and the mask of moves that stay on the
//! grid. Every action vector follows the space's actions ([`ViewGrid::actions`]: 7, or 9 with
//! darker and brighter).

use super::net::{HISTORY, PolicyInput};
use crate::cache::FeatureCache;
use crate::cache::LevelShape;
use crate::config::DeeperLevels;
use crate::grid::{Action, CameraState, ViewGrid};
use anyhow::{Result, ensure};
use burn::tensor::{Device, Tensor, TensorData};

/// What an invalid action's value is pushed down by before an argmax or a softmax.
pub const MASK_PENALTY: f32 = -1.0e9;

/// C_t: one-hot over the grid's views ([`ViewGrid::view_of`]: `lon * n_lat + lat` on a product
/// grid, the nadir once on DCCL's spaces), then one-hot over its scales, then, on a space with
/// brightness levels, one-hot over them ([`ViewGrid::camera_values`] in all).
///
/// # Panics
/// If `s` is off the grid.
pub fn camera_one_hot(grid: &ViewGrid, s: CameraState) -> Vec<f32> {
    let mut v = vec![0.0; grid.camera_values()];
    v[grid.view_of(s).unwrap_or_else(|| panic!("state {s} is off the grid"))] = 1.0;
    v[grid.n_views() + s.scale_idx] = 1.0;
    if !grid.brightness.is_empty() {
        v[grid.n_views() + grid.n_scale() + s.bright_idx] = 1.0;
    }
    v
}

/// HA_t: the last [`HISTORY`] actions, oldest first, one-hot each over `n_actions` (the
/// space's [`ViewGrid::n_actions`]); `None` (before the episode's first move) is all zeros.
pub fn history_one_hot(history: &[Option<Action>; HISTORY], n_actions: usize) -> Vec<f32> {
    let mut v = vec![0.0; HISTORY * n_actions];
    for (i, a) in history.iter().enumerate() {
        if let Some(a) = a {
            v[i * n_actions + a.index()] = 1.0;
        }
    }
    v
}

/// The history after taking `action`: drop the oldest, append `action`.
pub fn push_history(history: &[Option<Action>; HISTORY], action: Action) -> [Option<Action>; HISTORY] {
    let mut h = [None; HISTORY];
    h[..HISTORY - 1].copy_from_slice(&history[1..]);
    h[HISTORY - 1] = Some(action);
    h
}

/// Per action of the space: 0 for one that keeps the camera on the grid, [`MASK_PENALTY`] for
/// one that leaves it.
pub fn action_mask(grid: &ViewGrid, s: CameraState) -> Vec<f32> {
    grid.valid_actions(s).into_iter().map(|ok| if ok { 0.0 } else { MASK_PENALTY }).collect()
}

/// The valid action with the highest value (ties to the lower action index): `values` and
/// `valid` hold one entry per action of the space, in [`Action::EVERY`] order. `Stop` is always
/// valid, so there is always one.
///
/// # Panics
/// If `values` and `valid` differ in length.
pub fn masked_argmax(values: &[f32], valid: &[bool]) -> Action {
    assert_eq!(values.len(), valid.len(), "masked_argmax: one value per action");
    let mut best = Action::Stop;
    let mut best_v = f32::NEG_INFINITY;
    for ((&v, &ok), a) in values.iter().zip(valid).zip(&Action::EVERY) {
        if ok && v > best_v {
            best = *a;
            best_v = v;
        }
    }
    best
}

/// A level's `[channels, h, w]` map `map` of shape `from`, resized by nearest neighbour to
/// `to`'s height and width, appended to `out`.
pub fn resize_level(map: &[f32], from: &LevelShape, to: &LevelShape, out: &mut Vec<f32>) {
    assert_eq!(map.len(), from.channels * from.height * from.width, "a whole map");
    for c in 0..from.channels {
        for y in 0..to.height {
            let sy = y * from.height / to.height;
            let row = &map[(c * from.height + sy) * from.width..][..from.width];
            out.extend((0..to.width).map(|x| row[x * from.width / to.width]));
        }
    }
}

/// The shapes the policy reads the cache's levels `levels` at: each its own, or every deeper
/// level at the first's height and width.
pub fn read_shapes(levels: &[LevelShape], deeper: DeeperLevels) -> Vec<LevelShape> {
    let first = levels[0];
    levels
        .iter()
        .map(|l| match deeper {
            DeeperLevels::OwnSize => *l,
            DeeperLevels::Resized => LevelShape { height: first.height, width: first.width, ..*l },
        })
        .collect()
}

/// F_t of one observation as the policy reads it, from the maps of the cache's `levels`: one
/// `[1, c, h, w]` tensor per level at its shape of `shapes` ([`read_shapes`]).
pub fn live_features(
    maps: &[Vec<f32>],
    levels: &[LevelShape],
    shapes: &[LevelShape],
    device: &Device,
) -> Vec<Tensor<4>> {
    maps.iter()
        .zip(levels.iter().zip(shapes))
        .map(|(map, (from, to))| {
            let mut v = Vec::with_capacity(to.channels * to.height * to.width);
            resize_level(map, from, to, &mut v);
            Tensor::from_data(TensorData::new(v, [1, to.channels, to.height, to.width]), device)
        })
        .collect()
}

/// `left` and `right` swapped: the move of the world mirrored left to right; every other
/// action as it is.
pub fn mirror_action(a: Action) -> Action {
    match a {
        Action::Left => Action::Right,
        Action::Right => Action::Left,
        other => other,
    }
}

/// The observation of the mirrored world: `left` and `right` swapped in its history (the
/// record and the camera state are the same: the camera has not moved).
pub fn mirror_observation(o: &Observation) -> Observation {
    Observation { history: o.history.map(|a| a.map(mirror_action)), ..*o }
}

/// Every record's F_t and D_t, in memory, ready to batch.
pub struct FeatureTable {
    /// The shape each level is read at (its own, or P3's height and width).
    pub shapes: Vec<LevelShape>,
    /// Values of D_t.
    pub box_values: usize,
    /// Whether C_t reaches the policy (zeros otherwise).
    pub camera_input: bool,
    /// Whether C_t says the longitude (`policy.camera_longitude`; otherwise the first one's).
    pub camera_longitude: bool,
    /// Per level, every record's map, record after record.
    features: Vec<Vec<f32>>,
    boxes: Vec<f32>,
    records: usize,
}

impl FeatureTable {
    /// Reads the first `levels` levels of every record of `cache`, the deeper ones as `deeper`
    /// says.
    pub fn load(cache: &FeatureCache, levels: usize, deeper: DeeperLevels) -> Result<Self> {
        let h = &cache.header;
        ensure!(
            levels >= 1 && levels <= h.levels.len(),
            "the cache in {} has {} level(s); {levels} requested (rebuild it with `{} --levels {levels}`)",
            cache.dir.display(),
            h.levels.len(),
            crate::artifacts::MAKE_CACHE
        );
        let stored = &h.levels[..levels];
        let shapes = read_shapes(stored, deeper);
        let n = h.n_records();
        let mut features: Vec<Vec<f32>> =
            shapes.iter().map(|s| Vec::with_capacity(n * s.channels * s.height * s.width)).collect();
        let mut boxes = Vec::with_capacity(n * h.box_values);
        for r in 0..n {
            let rec = cache.read_record(r)?;
            boxes.extend_from_slice(&rec.boxes);
            for (l, out) in features.iter_mut().enumerate() {
                resize_level(&rec.levels[l], &stored[l], &shapes[l], out);
            }
        }
        Ok(Self {
            shapes,
            box_values: h.box_values,
            camera_input: true,
            camera_longitude: true,
            features,
            boxes,
            records: n,
        })
    }

    /// The inputs a policy trained with `policy` reads from `cache`: its levels, and D_t and
    /// C_t zeroed where the config switches them off.
    pub fn for_policy(cache: &FeatureCache, policy: &crate::config::PolicyConfig) -> Result<Self> {
        let mut t = Self::load(cache, policy.feature_levels, policy.deeper_levels)?;
        if !policy.boxes_input {
            t.boxes.fill(0.0);
        }
        (t.camera_input, t.camera_longitude) = (policy.camera_input, policy.camera_longitude);
        Ok(t)
    }

    /// C_t of `s` as the policy sees it: the one-hot (at the first longitude when the longitude
    /// is withheld), or zeros when the camera input is off.
    pub fn camera(&self, grid: &ViewGrid, s: CameraState) -> Vec<f32> {
        match (self.camera_input, self.camera_longitude) {
            (false, _) => vec![0.0; grid.camera_values()],
            (true, true) => camera_one_hot(grid, s),
            (true, false) => camera_one_hot(grid, CameraState { lon_idx: 0, ..s }),
        }
    }

    /// A table of one level from its parts: `features` holds `[channels, height, width]` per
    /// record, `boxes` `box_values` per record.
    ///
    /// # Panics
    /// If the lengths do not agree.
    pub fn from_parts(
        (channels, height, width): (usize, usize, usize),
        box_values: usize,
        features: Vec<f32>,
        boxes: Vec<f32>,
    ) -> Self {
        Self::from_levels(vec![LevelShape { stride: 8, channels, height, width }], box_values, vec![features], boxes)
    }

    /// A table from its parts: per level of `shapes` (as the policy reads them), its map of
    /// every record, record after record; `boxes` holds `box_values` per record.
    ///
    /// # Panics
    /// If the lengths do not agree.
    pub fn from_levels(shapes: Vec<LevelShape>, box_values: usize, features: Vec<Vec<f32>>, boxes: Vec<f32>) -> Self {
        assert!(!shapes.is_empty() && shapes.len() == features.len(), "one map per level");
        let per = |s: &LevelShape| s.channels * s.height * s.width;
        assert!(per(&shapes[0]) > 0 && features[0].len().is_multiple_of(per(&shapes[0])), "features of whole records");
        let records = features[0].len() / per(&shapes[0]);
        assert!(shapes.iter().zip(&features).all(|(s, f)| f.len() == records * per(s)), "every level of every record");
        assert_eq!(records * box_values, boxes.len(), "one D_t per record");
        Self { shapes, box_values, camera_input: true, camera_longitude: true, features, boxes, records }
    }

    /// Width of encoder(F_t) for this table's levels: 256 per level.
    pub fn embedding_width(&self) -> usize {
        super::encoder::BRANCH_WIDTH * self.shapes.len()
    }

    /// Channels of each level, shallowest first.
    pub fn level_channels(&self) -> Vec<usize> {
        self.shapes.iter().map(|s| s.channels).collect()
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.records
    }

    /// Whether the table has no record.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Level `l`'s map of record `r`, `[channels, height, width]` at the level's shape.
    pub fn level_map(&self, l: usize, r: usize) -> &[f32] {
        let s = &self.shapes[l];
        let per = s.channels * s.height * s.width;
        &self.features[l][r * per..(r + 1) * per]
    }

    /// D_t of record `r`.
    pub fn boxes(&self, r: usize) -> &[f32] {
        &self.boxes[r * self.box_values..(r + 1) * self.box_values]
    }

    /// F_t of records `rs`, one `[len, c_l, h_l, w_l]` tensor per level, those rows where
    /// `mirror` is true (an empty `mirror`: none) flipped along their width.
    pub fn features_tensor_mirrored(&self, rs: &[usize], mirror: &[bool], device: &Device) -> Vec<Tensor<4>> {
        (0..self.shapes.len())
            .map(|l| {
                let s = &self.shapes[l];
                let mut data = Vec::with_capacity(rs.len() * s.channels * s.height * s.width);
                for (i, &r) in rs.iter().enumerate() {
                    if mirror.get(i).copied().unwrap_or(false) {
                        for row in self.level_map(l, r).chunks(s.width) {
                            data.extend(row.iter().rev());
                        }
                    } else {
                        data.extend_from_slice(self.level_map(l, r));
                    }
                }
                Tensor::from_data(TensorData::new(data, [rs.len(), s.channels, s.height, s.width]), device)
            })
            .collect()
    }

    /// D_t of record `r`, mirrored left to right when `mirror`: each detected box's centre x
    /// becomes 1 - x (the zero padding after the last box stays zero).
    pub fn boxes_mirrored(&self, r: usize, mirror: bool) -> Vec<f32> {
        let mut v = self.boxes(r).to_vec();
        if mirror {
            for b in v.chunks_mut(crate::cache::VALUES_PER_BOX) {
                if b.iter().any(|&x| x != 0.0) {
                    b[0] = 1.0 - b[0];
                }
            }
        }
        v
    }

    /// F_t of records `rs`, one `[len, c_l, h_l, w_l]` tensor per level.
    pub fn features_tensor(&self, rs: &[usize], device: &Device) -> Vec<Tensor<4>> {
        self.features_tensor_mirrored(rs, &[], device)
    }
}

/// One observation, by reference into a [`FeatureTable`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Observation {
    /// The cache record of the current image.
    pub record: usize,
    /// The camera state.
    pub state: CameraState,
    /// The last three actions, oldest first.
    pub history: [Option<Action>; HISTORY],
}

/// A `[b, ...]` rows tensor from row vectors.
pub fn rows_tensor(rows: &[Vec<f32>], width: usize, device: &Device) -> Tensor<2> {
    let data: Vec<f32> = rows.iter().flatten().copied().collect();
    Tensor::from_data(TensorData::new(data, [rows.len(), width]), device)
}

/// The policy input of a batch of observations.
pub fn batch_input(table: &FeatureTable, grid: &ViewGrid, obs: &[Observation], device: &Device) -> PolicyInput {
    batch_input_mirrored(table, grid, obs, &[], device)
}

/// [`batch_input`] with the rows where `mirror` is true mirrored left to right (the input of
/// the mirrored world, for `bc.hflip_probability`): F_t flipped along its width, D_t by
/// [`FeatureTable::boxes_mirrored`], HA_t by [`mirror_observation`]; C_t as it is.
pub fn batch_input_mirrored(
    table: &FeatureTable,
    grid: &ViewGrid,
    obs: &[Observation],
    mirror: &[bool],
    device: &Device,
) -> PolicyInput {
    let flip = |i: usize| mirror.get(i).copied().unwrap_or(false);
    let rs: Vec<usize> = obs.iter().map(|o| o.record).collect();
    let boxes: Vec<Vec<f32>> = obs.iter().enumerate().map(|(i, o)| table.boxes_mirrored(o.record, flip(i))).collect();
    let camera: Vec<Vec<f32>> = obs.iter().map(|o| table.camera(grid, o.state)).collect();
    let history: Vec<Vec<f32>> = obs
        .iter()
        .enumerate()
        .map(|(i, o)| history_one_hot(&if flip(i) { mirror_observation(o) } else { *o }.history, grid.n_actions()))
        .collect();
    PolicyInput {
        features: table.features_tensor_mirrored(&rs, mirror, device),
        boxes: rows_tensor(&boxes, table.box_values, device),
        camera: rows_tensor(&camera, grid.camera_values(), device),
        history: rows_tensor(&history, HISTORY * grid.n_actions(), device),
    }
}

/// The policy input of a batch without F_t (a `[b, 1, 1, 1]` placeholder): for
/// [`Policy::head`](super::Policy::head) on precomputed embeddings.
pub fn side_input(table: &FeatureTable, grid: &ViewGrid, obs: &[Observation], device: &Device) -> PolicyInput {
    let boxes: Vec<Vec<f32>> = obs.iter().map(|o| table.boxes(o.record).to_vec()).collect();
    let camera: Vec<Vec<f32>> = obs.iter().map(|o| table.camera(grid, o.state)).collect();
    let history: Vec<Vec<f32>> = obs.iter().map(|o| history_one_hot(&o.history, grid.n_actions())).collect();
    PolicyInput {
        features: vec![Tensor::zeros([obs.len(), 1, 1, 1], device)],
        boxes: rows_tensor(&boxes, table.box_values, device),
        camera: rows_tensor(&camera, grid.camera_values(), device),
        history: rows_tensor(&history, HISTORY * grid.n_actions(), device),
    }
}

/// The `[b, width]` rows of `embeddings` (one `width`-wide row per record) for `obs`.
pub fn embedding_tensor(embeddings: &[f32], width: usize, obs: &[Observation], device: &Device) -> Tensor<2> {
    let mut data = Vec::with_capacity(obs.len() * width);
    for o in obs {
        data.extend_from_slice(&embeddings[o.record * width..(o.record + 1) * width]);
    }
    Tensor::from_data(TensorData::new(data, [obs.len(), width]), device)
}

/// The `[b, n_actions]` mask tensor of a batch of observations.
/// [`mask_tensor`] with `left` and `right` swapped in the rows where `mirror` is true: the
/// moves the mirrored world allows (the same on a grid whose longitude wraps).
pub fn mask_tensor_mirrored(grid: &ViewGrid, obs: &[Observation], mirror: &[bool], device: &Device) -> Tensor<2> {
    let rows: Vec<Vec<f32>> = obs
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let m = action_mask(grid, o.state);
            if mirror.get(i).copied().unwrap_or(false) {
                grid.actions().iter().map(|&a| m[mirror_action(a).index()]).collect()
            } else {
                m
            }
        })
        .collect();
    rows_tensor(&rows, grid.n_actions(), device)
}

pub fn mask_tensor(grid: &ViewGrid, obs: &[Observation], device: &Device) -> Tensor<2> {
    mask_tensor_mirrored(grid, obs, &[], device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hots_and_history() {
        let g = ViewGrid::carla_aod();
        let c = camera_one_hot(&g, CameraState::new(2, 1, 4));
        assert_eq!(c.len(), 29);
        assert_eq!(c.iter().sum::<f32>(), 2.0);
        assert_eq!((c[2 * 3 + 1], c[24 + 4]), (1.0, 1.0));
        // On Small Airport's space (the nadir once: 10 views) every state has its own C_t, one
        // view and one scale set.
        let sa = ViewGrid::small_airport();
        let all: Vec<Vec<f32>> = sa.states().map(|s| camera_one_hot(&sa, s)).collect();
        assert!(
            all.iter()
                .all(|c| c.len() == 15 && c[..10].iter().sum::<f32>() == 1.0 && c[10..].iter().sum::<f32>() == 1.0)
        );
        assert!(all.iter().enumerate().all(|(i, c)| all[..i].iter().all(|d| d != c)), "distinct per state");
        let h = push_history(&[None, None, Some(Action::Up)], Action::Left);
        assert_eq!(h, [None, Some(Action::Up), Some(Action::Left)]);
        let v = history_one_hot(&h, Action::COUNT);
        assert_eq!(v.iter().sum::<f32>(), 2.0);
        assert_eq!((v[7 + Action::Up.index()], v[14 + Action::Left.index()]), (1.0, 1.0));
    }

    #[test]
    fn the_mirrored_input_flips_f_t_the_box_centres_and_left_and_right() {
        let device = crate::backend::device(crate::backend::BackendKind::Flex, 0);
        let (c, h, w) = (1, 2, 3);
        let features: Vec<f32> = (0..6).map(|i| i as f32).collect();
        let mut boxes = vec![0.0; crate::cache::BOX_VALUES];
        boxes[..5].copy_from_slice(&[0.25, 0.5, 0.1, 0.2, 0.9]);
        let table = FeatureTable::from_parts((c, h, w), crate::cache::BOX_VALUES, features, boxes.clone());
        let f = table.features_tensor_mirrored(&[0, 0], &[true, false], &device);
        let v: Vec<f32> = f[0].clone().into_data().try_to_vec().unwrap();
        assert_eq!(&v[..6], &[2.0, 1.0, 0.0, 5.0, 4.0, 3.0], "each row reversed");
        assert_eq!(&v[6..], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0], "the unmirrored row as it is");
        let m = table.boxes_mirrored(0, true);
        assert_eq!(&m[..5], &[0.75, 0.5, 0.1, 0.2, 0.9]);
        assert!(m[5..].iter().all(|&x| x == 0.0), "the padding stays zero");
        assert_eq!(table.boxes_mirrored(0, false), boxes);
        let o = Observation {
            record: 0,
            state: CameraState::new(0, 0, 0),
            history: [None, Some(Action::Left), Some(Action::Up)],
        };
        assert_eq!(mirror_observation(&o).history, [None, Some(Action::Right), Some(Action::Up)]);
        assert_eq!(Action::ALL.map(mirror_action)[2..4], [Action::Right, Action::Left]);
        // On a grid that does not wrap, the mirrored world's allowed moves are swapped too.
        let g = ViewGrid {
            longitudes_deg: vec![0.0, 45.0],
            wrap_longitude: false,
            latitudes_deg: vec![30.0],
            distances_m: vec![40.0],
            nadir: false,
            brightness: Vec::new(),
        };
        let rows = |mirror: bool| -> Vec<f32> {
            mask_tensor_mirrored(&g, &[o], &[mirror], &device).into_data().try_to_vec().unwrap()
        };
        let (plain, mirrored) = (rows(false), rows(true));
        assert_eq!((plain[Action::Left.index()], plain[Action::Right.index()]), (MASK_PENALTY, 0.0));
        assert_eq!((mirrored[Action::Left.index()], mirrored[Action::Right.index()]), (0.0, MASK_PENALTY));
    }

    #[test]
    fn withholding_the_longitude_puts_every_camera_at_the_first() {
        let g = ViewGrid::carla_aod();
        let mut table = FeatureTable::from_parts((1, 1, 1), 100, vec![0.0; 2], vec![0.0; 200]);
        table.camera_longitude = false;
        for lon in 0..g.n_lon() {
            assert_eq!(table.camera(&g, CameraState::new(lon, 2, 3)), camera_one_hot(&g, CameraState::new(0, 2, 3)));
        }
        table.camera_longitude = true;
        assert_eq!(table.camera(&g, CameraState::new(5, 2, 3)), camera_one_hot(&g, CameraState::new(5, 2, 3)));
    }

    #[test]
    fn deeper_levels_are_read_at_their_own_size_or_resized_to_the_first() {
        let shapes = [
            LevelShape { stride: 8, channels: 1, height: 2, width: 4 },
            LevelShape { stride: 16, channels: 2, height: 1, width: 2 },
        ];
        let p3: Vec<f32> = (0..8).map(|i| i as f32).collect();
        let p4 = vec![10.0, 11.0, 20.0, 21.0];
        assert_eq!(read_shapes(&shapes, DeeperLevels::OwnSize), shapes);
        let resized = read_shapes(&shapes, DeeperLevels::Resized);
        assert_eq!(resized[1], LevelShape { stride: 16, channels: 2, height: 2, width: 4 });
        let dev = crate::backend::device(crate::backend::BackendKind::Flex, 0);
        let maps = [p3.clone(), p4.clone()];
        let levels = shapes;
        let values = |shapes: &[LevelShape]| -> Vec<Vec<f32>> {
            live_features(&maps, &levels, shapes, &dev)
                .into_iter()
                .map(|t| t.into_data().try_to_vec().unwrap())
                .collect()
        };
        let own = values(&read_shapes(&shapes, DeeperLevels::OwnSize));
        assert_eq!(own, vec![p3.clone(), p4]);
        let up = values(&resized);
        assert_eq!(up[0], p3);
        assert_eq!(
            up[1],
            [10.0, 10.0, 11.0, 11.0, 10.0, 10.0, 11.0, 11.0, 20.0, 20.0, 21.0, 21.0, 20.0, 20.0, 21.0, 21.0]
        );
    }

    #[test]
    fn masking_never_lets_an_invalid_move_through() {
        let g = ViewGrid::quarter_hemisphere();
        for s in g.states() {
            let valid = g.valid_actions(s);
            let mask = action_mask(&g, s);
            // Whatever the values, even with an invalid move far ahead, the choice is valid.
            for favoured in 0..Action::COUNT {
                let mut values = [0.0f32; Action::COUNT];
                values[favoured] = 1.0e6;
                let a = masked_argmax(&values, &valid);
                assert!(g.step(s, a).is_some(), "{s}: {a:?}");
                let masked: Vec<f32> = values.iter().zip(&mask).map(|(v, m)| v + m).collect();
                let best = (0..Action::COUNT).max_by(|&i, &j| masked[i].total_cmp(&masked[j])).unwrap();
                assert!(valid[best]);
            }
        }
        // At the grid's corner (0, 0, 0) without wrap: no down, no left, no forward.
        let valid = g.valid_actions(CameraState::new(0, 0, 0));
        assert_eq!(valid, [true, false, false, true, false, true, true]);
    }

    #[test]
    fn a_space_with_brightness_has_nine_actions_in_every_input() {
        let g = ViewGrid::virtual_park();
        let dark = CameraState::new(1, 1, 2);
        let s = dark.with_brightness(g.n_bright() - 1);
        // C_t: 10 views + 5 scales + 5 brightness levels, one of each.
        let c = camera_one_hot(&g, s);
        assert_eq!(c.len(), 10 + 5 + 5);
        assert_eq!(c.iter().sum::<f32>(), 3.0);
        assert_eq!(c[15 + g.n_bright() - 1], 1.0);
        assert_ne!(camera_one_hot(&g, dark), c, "brightness reaches C_t");
        // HA_t: three one-hots over nine actions.
        let v = history_one_hot(&[Some(Action::Darker), None, Some(Action::Brighter)], g.n_actions());
        assert_eq!(v.len(), 27);
        assert_eq!(
            (v[Action::Darker.index()], v[18 + Action::Brighter.index()], v.iter().sum::<f32>()),
            (1.0, 1.0, 2.0)
        );
        // The mask: at the brightest level, brighter is closed; the argmax never takes it.
        let mask = action_mask(&g, s);
        assert_eq!(mask.len(), 9);
        assert_eq!((mask[Action::Darker.index()], mask[Action::Brighter.index()]), (0.0, MASK_PENALTY));
        let mut values = vec![0.0f32; 9];
        values[Action::Brighter.index()] = 1.0e6;
        values[Action::Darker.index()] = 1.0;
        assert_eq!(masked_argmax(&values, &g.valid_actions(s)), Action::Darker);
        assert_eq!(masked_argmax(&values, &g.valid_actions(dark)), Action::Brighter);
        let device = crate::backend::device(crate::backend::BackendKind::Flex, 0);
        let o = Observation { record: 0, state: s, history: [None; HISTORY] };
        assert_eq!(mask_tensor(&g, &[o, o], &device).dims(), [2, 9]);
    }
}
