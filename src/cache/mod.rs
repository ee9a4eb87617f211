//! One pass of the frozen detector over the whole dataset (Section III-C, III-D): per image
//! the shallowest FPN features F_t (or the N shallowest), the detections and D_t, and the
//! per-state mAP matrix M. The policy stages read only this, so RL never runs the detector.

pub mod build;
pub mod matrix;
pub mod store;

pub use build::{CacheStats, build_cache, dataset_checksum, scenario_images};
pub use matrix::{MAP_MATRIX_FILE, MapMatrix};
pub use store::{CacheError, CacheHeader, CacheRecord, CacheWriter, FeatureCache};

/// File name of the detections (COCO results format) inside a cache folder.
pub const DETECTIONS_FILE: &str = "detections.json";
/// File name of the build statistics inside a cache folder.
pub const STATS_FILE: &str = "stats.json";
