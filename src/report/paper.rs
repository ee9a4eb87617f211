//! The paper's own numbers that the report sets ours beside, copied from its tables (FCOS
//! detector; CARLA-AOD unless said otherwise). Table V's one-layer CARLA-AOD entry (0.830)
//! disagrees with Tables II and VI (0.873 for the same final model); both are quoted as printed.

/// Table II, CARLA-AOD, FCOS: (column, our policy name, mAP@0.5).
pub const TABLE_II_CARLA_FCOS: [(&str, &str, f64); 4] =
    [("Original", "original", 0.808), ("DCCL", "dccl", 0.831), ("Behavior Clone", "bc", 0.857), ("Ours", "dqn", 0.873)];

/// The paper's mAP@0.5 for our policy `name` (Table II, CARLA-AOD, FCOS), if it has one.
pub fn table_ii(name: &str) -> Option<f64> {
    TABLE_II_CARLA_FCOS.iter().find(|(_, n, _)| *n == name).map(|&(_, _, v)| v)
}

/// Table III, FCOS: steps per second of DCCL and of the paper's method.
pub const TABLE_III_FCOS: [(&str, f64); 2] = [("DCCL", 12.7), ("Ours", 19.8)];

/// Table IV (FCOS; its best entry, 0.873, is Table II's CARLA-AOD result): (discount factor γ,
/// learning rate, mAP@0.5).
pub const TABLE_IV: [(f64, f64, f64); 15] = [
    (0.97, 0.01, 0.841),
    (0.97, 0.005, 0.842),
    (0.97, 0.001, 0.846),
    (0.97, 0.0005, 0.821),
    (0.97, 0.0001, 0.837),
    (0.98, 0.01, 0.856),
    (0.98, 0.005, 0.849),
    (0.98, 0.001, 0.873),
    (0.98, 0.0005, 0.845),
    (0.98, 0.0001, 0.841),
    (0.99, 0.01, 0.863),
    (0.99, 0.005, 0.862),
    (0.99, 0.001, 0.845),
    (0.99, 0.0005, 0.847),
    (0.99, 0.0001, 0.847),
];

/// The paper's Table IV entry for (γ, lr), if it has one.
pub fn table_iv(gamma: f64, lr: f64) -> Option<f64> {
    TABLE_IV.iter().find(|&&(g, l, _)| close(g, gamma) && close(l, lr)).map(|&(_, _, v)| v)
}

/// Table V's originals (no AOD) on SA, VP and CARLA-AOD.
pub const TABLE_V_ORIGINAL: [f64; 3] = [0.676, 0.669, 0.808];

/// Table V: (feature layers, mAP@0.5 on SA, VP, CARLA-AOD, FPS).
pub const TABLE_V: [(usize, [f64; 3], f64); 5] = [
    (1, [0.832, 0.824, 0.830], 19.8),
    (2, [0.829, 0.834, 0.851], 17.5),
    (3, [0.827, 0.794, 0.846], 14.4),
    (4, [0.832, 0.812, 0.844], 12.9),
    (5, [0.829, 0.801, 0.849], 12.7),
];

/// The paper's Table V row for `layers` feature layers: (CARLA-AOD mAP@0.5, FPS).
pub fn table_v(layers: f64) -> Option<(f64, f64)> {
    TABLE_V.iter().find(|(l, _, _)| close(*l as f64, layers)).map(|&(_, m, fps)| (m[2], fps))
}

/// Table VI: (components on top of the original detector, mAP@0.5 on SA, VP, CARLA-AOD).
pub const TABLE_VI: [(&str, [f64; 3]); 4] = [
    ("original detector only", [0.676, 0.669, 0.808]),
    ("+ shallow features", [0.813, 0.824, 0.828]),
    ("+ shallow features + action prediction", [0.826, 0.827, 0.835]),
    ("+ shallow features + action prediction + behavior cloning", [0.827, 0.831, 0.873]),
];

/// The paper's Table VI CARLA-AOD entry for an ablation row named `name`, matched by the
/// component it adds last (`... cloning`, `... prediction`, `... shallow ...`, `original`).
pub fn table_vi(name: &str) -> Option<f64> {
    let n = name.to_lowercase();
    let row = if n.contains("clon") {
        3
    } else if n.contains("prediction") {
        2
    } else if n.contains("shallow") {
        1
    } else if n.contains("original") {
        0
    } else {
        return None;
    };
    Some(TABLE_VI[row].1[2])
}

/// Equal up to rounding of the numbers as written in a JSON file.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_ups_find_the_printed_numbers() {
        assert_eq!(table_ii("dqn"), Some(0.873));
        assert_eq!(table_ii("random"), None);
        assert_eq!(table_iv(0.98, 0.001), Some(0.873));
        assert_eq!(table_iv(0.97, 0.0005), Some(0.821));
        assert_eq!(table_iv(0.95, 0.001), None);
        assert_eq!(table_v(2.0), Some((0.851, 17.5)));
        assert_eq!(table_v(6.0), None);
        assert_eq!(table_vi("+ behaviour cloning, encoder fine-tuned"), Some(0.873));
        assert_eq!(table_vi("+ action prediction"), Some(0.835));
        assert_eq!(table_vi("+ shallow features (RL only)"), Some(0.828));
        assert_eq!(table_vi("original"), Some(0.808));
        assert_eq!(table_vi("something else"), None);
    }
}
