//! One pass of the frozen detector over the whole dataset (Section III-C, III-D): per image
//! the shallowest FPN features F_t (or the N shallowest), the detections and D_t, and the
//! per-state mAP matrix M. The policy stages read only this, so RL never runs the detector.
//! Also the environments the policies learn in: the cache itself, or the held-out one
//! ([`heldout`]), and [`ensure_cache`], which builds a cache unless a current one is there.

mod build;
pub mod heldout;
mod store;

pub use build::{
    CacheOutcome, CacheStats, boxes_vector, build_cache, checked_cache, dataset_checksum, ensure_cache, scenario_images,
};
pub use store::{
    BOX_VALUES, CacheError, CacheHeader, CacheRecord, CacheWriter, DTYPE, FORMAT, FeatureCache, LevelShape,
    RecordField, TOP_BOXES, VALUES_PER_BOX, VERSION,
};
