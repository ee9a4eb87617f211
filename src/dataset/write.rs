//! Writing a dataset: images go into a staging folder as they are made (from any thread),
//! the JSON files last, and the finished folder is renamed into place in one step.

use super::coco::{ANNOTATIONS_FILE, CocoFile, GRID_FILE, SPLIT_FILE, SplitFile, image_file_name};
use crate::fsutil::{StagingDir, write_json_atomic};
use crate::grid::{CameraState, ViewGrid};
use anyhow::{Context, Result};
use std::path::PathBuf;

/// A dataset folder under construction.
pub struct DatasetWriter {
    staging: StagingDir,
}

impl DatasetWriter {
    /// Starts writing a dataset that will become `target`; fails if it exists, unless `replace`.
    pub fn create(target: &std::path::Path, replace: bool) -> Result<Self> {
        Ok(Self { staging: StagingDir::new(target, replace)? })
    }

    /// Encodes one image as PNG at its place in the format and returns its relative file name.
    /// Safe to call from several threads at once.
    pub fn write_image(&self, scenario: &str, state: CameraState, image: &image::RgbImage) -> Result<String> {
        let file_name = image_file_name(scenario, state);
        let path = self.staging.path().join(&file_name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        image
            .save_with_format(&path, image::ImageFormat::Png)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(file_name)
    }

    /// Writes `annotations.json`, `grid.json` and `split.json` and moves the folder into place.
    pub fn finish(self, coco: &CocoFile, grid: &ViewGrid, split: &SplitFile) -> Result<PathBuf> {
        let dir = self.staging.path();
        write_json_atomic(&dir.join(GRID_FILE), grid)?;
        write_json_atomic(&dir.join(SPLIT_FILE), split)?;
        // Compact: the annotations of the full benchmark are several MB pretty-printed.
        let bytes = serde_json::to_vec(coco).context("serialising annotations")?;
        crate::fsutil::write_atomic(&dir.join(ANNOTATIONS_FILE), &bytes)?;
        self.staging.commit()
    }
}
