//! Loading a dataset folder with full validation (to be written).

use super::Dataset;
use std::path::Path;

/// Why a dataset folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// Placeholder.
    #[error("{0}")]
    Other(String),
}

impl Dataset {
    /// Loads and validates the dataset in `root`.
    pub fn load(root: &Path) -> Result<Dataset, DatasetError> {
        Err(DatasetError::Other(format!(
            "loading {} is not written yet",
            root.display()
        )))
    }
}
