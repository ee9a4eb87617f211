//! The paper's own numbers that the report sets ours beside, copied from its tables (Table II
//! and III for the five heads we have, FCOS, ATSS, CenterNet, RetinaNet and Faster R-CNN; the
//! others FCOS; CARLA-AOD unless said otherwise). Table V's one-layer CARLA-AOD entry (0.830)
//! disagrees with Tables II and VI (0.873 for the same final model); both are quoted as printed.

use crate::config::DetectorHead;
use crate::grid::ViewGrid;

/// Table II's four columns per dataset: the paper's column name and our policy's name.
pub const TABLE_II_COLUMNS: [(&str, &str); 4] =
    [("Original", "original"), ("DCCL", "dccl"), ("Behavior Clone", "bc"), ("Ours", "dqn")];

/// A dataset of the paper's Table II.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PaperDataset {
    /// Small Airport (DCCL's): its view space has a nadir and no brightness levels.
    SmallAirport,
    /// Virtual Park (DCCL's): a nadir and brightness levels.
    VirtualPark,
    /// CARLA-AOD (the paper's own): a longitude x latitude x distance product.
    CarlaAod,
}

impl PaperDataset {
    /// The dataset whose view space `grid` has (what `sa-like`, `vp-like`, an imported SA or VP
    /// and the benchmark each have): a nadir with brightness levels is Virtual Park's, a nadir
    /// alone Small Airport's, anything else is compared with CARLA-AOD.
    pub fn of_grid(grid: &ViewGrid) -> Self {
        match (grid.nadir, grid.brightness.is_empty()) {
            (true, false) => Self::VirtualPark,
            (true, true) => Self::SmallAirport,
            _ => Self::CarlaAod,
        }
    }

    /// Its name in the paper.
    pub fn name(self) -> &'static str {
        match self {
            Self::SmallAirport => "SA",
            Self::VirtualPark => "VP",
            Self::CarlaAod => "CARLA-AOD",
        }
    }

    /// Table II, FCOS: mAP@0.5 of Original, DCCL, Behavior Clone and Ours.
    pub fn table_ii_fcos(self) -> [f64; 4] {
        match self {
            Self::SmallAirport => [0.676, 0.733, 0.805, 0.827],
            Self::VirtualPark => [0.669, 0.797, 0.800, 0.831],
            Self::CarlaAod => [0.808, 0.831, 0.857, 0.873],
        }
    }

    /// The paper's mAP@0.5 for our policy `name` (Table II, this dataset, FCOS), if it has one.
    pub fn table_ii(self, name: &str) -> Option<f64> {
        TABLE_II_COLUMNS.iter().position(|&(_, n)| n == name).map(|i| self.table_ii_fcos()[i])
    }

    /// Its column in Tables V and VI (SA, VP, CARLA-AOD).
    fn column(self) -> usize {
        match self {
            Self::SmallAirport => 0,
            Self::VirtualPark => 1,
            Self::CarlaAod => 2,
        }
    }

    /// Table II's Original (FCOS) on this dataset.
    pub fn original(self) -> f64 {
        self.table_ii_fcos()[0]
    }

    /// How a run's data, of `n_train` training and `n_test` test scenarios in this dataset's
    /// view space, differs from the paper's (a sentence without its final stop).
    pub fn data_difference(self, n_train: usize, n_test: usize) -> String {
        let ours = format!("here {n_train} training and {n_test} test scenarios");
        match self {
            Self::CarlaAod => format!(
                "The default benchmark is synthetic: procedural scenes rendered by `aod dataset generate`, not \
                 CARLA; {ours} where CARLA-AOD has 18 scenarios split 3:2"
            ),
            Self::SmallAirport => format!(
                "In Small Airport's view space; unless imported (`aod dataset import`), the scenes are the \
                 synthetic `sa-like` airports, not SA's own images; {ours} where SA has 90 scenes \
                 (4,500 images) in DCCL's original split"
            ),
            Self::VirtualPark => format!(
                "In Virtual Park's view space; unless imported (`aod dataset import`), the scenes are the \
                 synthetic `vp-like` parks, not VP's own images; {ours} where VP has 20 scenes (5,000 \
                 images) in DCCL's original split"
            ),
        }
    }
}

/// The paper's mAP@0.5 for our policy `name` (Table II, CARLA-AOD, FCOS), if it has one.
pub fn table_ii(name: &str) -> Option<f64> {
    PaperDataset::CarlaAod.table_ii(name)
}

/// Table II's row of `head` on `dataset`: mAP@0.5 of Original, DCCL, Behavior Clone and Ours.
pub fn table_ii_row(dataset: PaperDataset, head: DetectorHead) -> [f64; 4] {
    use PaperDataset::{CarlaAod, SmallAirport, VirtualPark};
    match (head, dataset) {
        (DetectorHead::Fcos, d) => d.table_ii_fcos(),
        (DetectorHead::Atss, SmallAirport) => [0.699, 0.765, 0.798, 0.825],
        (DetectorHead::Atss, VirtualPark) => [0.729, 0.871, 0.808, 0.833],
        (DetectorHead::Atss, CarlaAod) => [0.809, 0.839, 0.847, 0.845],
        (DetectorHead::Centernet, SmallAirport) => [0.719, 0.806, 0.783, 0.799],
        (DetectorHead::Centernet, VirtualPark) => [0.768, 0.857, 0.868, 0.880],
        (DetectorHead::Centernet, CarlaAod) => [0.752, 0.821, 0.783, 0.805],
        (DetectorHead::Retinanet, SmallAirport) => [0.681, 0.833, 0.829, 0.841],
        (DetectorHead::Retinanet, VirtualPark) => [0.622, 0.771, 0.770, 0.791],
        (DetectorHead::Retinanet, CarlaAod) => [0.765, 0.795, 0.771, 0.844],
        (DetectorHead::FasterRcnn, SmallAirport) => [0.716, 0.756, 0.834, 0.836],
        (DetectorHead::FasterRcnn, VirtualPark) => [0.687, 0.811, 0.777, 0.796],
        (DetectorHead::FasterRcnn, CarlaAod) => [0.806, 0.835, 0.821, 0.828],
    }
}

/// The row of Table II a run is set beside: its dataset's column and its detector's row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PaperRow {
    /// The dataset (by the run's view space, [`PaperDataset::of_grid`]).
    pub dataset: PaperDataset,
    /// The run's `detector.head`.
    pub head: DetectorHead,
}

impl PaperRow {
    /// Original, DCCL, Behavior Clone and Ours.
    pub fn values(self) -> [f64; 4] {
        table_ii_row(self.dataset, self.head)
    }

    /// The paper's mAP@0.5 for our policy `name`, if it has one.
    pub fn table_ii(self, name: &str) -> Option<f64> {
        TABLE_II_COLUMNS.iter().position(|&(_, n)| n == name).map(|i| self.values()[i])
    }

    /// The paper's Original.
    pub fn original(self) -> f64 {
        self.values()[0]
    }

    /// `CARLA-AOD, FCOS`.
    pub fn describe(self) -> String {
        format!("{}, {}", self.dataset.name(), self.head.display_name())
    }
}

/// Table III: steps per second of DCCL and of the paper's method with `head`'s detector.
pub fn table_iii(head: DetectorHead) -> [(&'static str, f64); 2] {
    let (dccl, ours) = match head {
        DetectorHead::Fcos => (12.7, 19.8),
        DetectorHead::Atss => (13.2, 18.3),
        DetectorHead::Centernet => (12.7, 20.4),
        DetectorHead::Retinanet => (10.8, 20.4),
        DetectorHead::FasterRcnn => (13.1, 22.6),
    };
    [("DCCL", dccl), ("Ours", ours)]
}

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

/// The paper's Table V row for `layers` feature layers: (mAP@0.5 on `dataset`, FPS).
pub fn table_v(dataset: PaperDataset, layers: f64) -> Option<(f64, f64)> {
    TABLE_V.iter().find(|(l, _, _)| close(*l as f64, layers)).map(|&(_, m, fps)| (m[dataset.column()], fps))
}

/// Table VI: (components on top of the original detector, mAP@0.5 on SA, VP, CARLA-AOD).
pub const TABLE_VI: [(&str, [f64; 3]); 4] = [
    ("original detector only", [0.676, 0.669, 0.808]),
    ("+ shallow features", [0.813, 0.824, 0.828]),
    ("+ shallow features + action prediction", [0.826, 0.827, 0.835]),
    ("+ shallow features + action prediction + behavior cloning", [0.827, 0.831, 0.873]),
];

/// The paper's Table VI entry on `dataset` for an ablation row named `name`, matched by the
/// component it adds last (`... cloning`, `... prediction`, `... shallow ...`, `original`).
pub fn table_vi(dataset: PaperDataset, name: &str) -> Option<f64> {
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
    Some(TABLE_VI[row].1[dataset.column()])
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
        let carla = PaperDataset::CarlaAod;
        assert_eq!(table_v(carla, 2.0), Some((0.851, 17.5)));
        assert_eq!(table_v(PaperDataset::VirtualPark, 2.0), Some((0.834, 17.5)));
        assert_eq!(table_v(PaperDataset::SmallAirport, 1.0), Some((0.832, 19.8)));
        assert_eq!(table_v(carla, 6.0), None);
        assert_eq!(table_vi(carla, "+ behaviour cloning, encoder fine-tuned"), Some(0.873));
        assert_eq!(table_vi(carla, "+ action prediction"), Some(0.835));
        assert_eq!(table_vi(carla, "+ shallow features (RL only)"), Some(0.828));
        assert_eq!(table_vi(carla, "original"), Some(0.808));
        assert_eq!(table_vi(PaperDataset::SmallAirport, "original"), Some(0.676));
        assert_eq!(table_vi(carla, "something else"), None);
        // Table II's columns per dataset; the originals agree with Tables V and VI.
        for d in [PaperDataset::SmallAirport, PaperDataset::VirtualPark, carla] {
            assert_eq!(d.original(), TABLE_V_ORIGINAL[d.column()]);
            assert_eq!(d.table_ii("original"), table_vi(d, "original"));
        }
        assert_eq!(PaperDataset::VirtualPark.table_ii("dccl"), Some(0.797));
        assert_eq!(PaperDataset::of_grid(&ViewGrid::small_airport()), PaperDataset::SmallAirport);
        assert_eq!(PaperDataset::of_grid(&ViewGrid::virtual_park()), PaperDataset::VirtualPark);
        assert_eq!(PaperDataset::of_grid(&ViewGrid::carla_aod()), carla);
        assert!(carla.data_difference(11, 6).contains("here 11 training and 6 test scenarios where CARLA-AOD"));
        assert!(PaperDataset::SmallAirport.data_difference(44, 36).contains("SA has 90 scenes"));
        assert!(PaperDataset::VirtualPark.data_difference(10, 8).contains("VP has 20 scenes"));
    }

    #[test]
    fn table_ii_rows_of_the_heads_are_the_papers() {
        let row = |dataset, head| PaperRow { dataset, head };
        let r = row(PaperDataset::CarlaAod, DetectorHead::Retinanet);
        assert_eq!(r.values(), [0.765, 0.795, 0.771, 0.844]);
        assert_eq!(r.table_ii("dqn"), Some(0.844));
        assert_eq!(r.original(), 0.765);
        assert_eq!(r.describe(), "CARLA-AOD, RetinaNet");
        assert_eq!(row(PaperDataset::VirtualPark, DetectorHead::Atss).table_ii("dccl"), Some(0.871));
        assert_eq!(row(PaperDataset::SmallAirport, DetectorHead::Centernet).table_ii("bc"), Some(0.783));
        for d in [PaperDataset::SmallAirport, PaperDataset::VirtualPark, PaperDataset::CarlaAod] {
            assert_eq!(row(d, DetectorHead::Fcos).values(), d.table_ii_fcos());
        }
        assert_eq!(table_iii(DetectorHead::Retinanet), [("DCCL", 10.8), ("Ours", 20.4)]);
        assert_eq!(table_iii(DetectorHead::Fcos), [("DCCL", 12.7), ("Ours", 19.8)]);
        assert_eq!(table_iii(DetectorHead::FasterRcnn), [("DCCL", 13.1), ("Ours", 22.6)]);
        assert_eq!(row(PaperDataset::CarlaAod, DetectorHead::FasterRcnn).table_ii("dccl"), Some(0.835));
    }
}
