//! A trained detector as later stages use it: its weights, the config it was trained with,
//! its class names and a checksum of its weights (what a cache records it was built by).

use super::heads::HeadPlan;
use super::model::Detector;
use crate::artifacts::DetectorFiles;
use crate::config::ExperimentConfig;
use anyhow::{Context, Result};
use burn::tensor::Device;
use std::path::Path;

/// A trained detector, loaded for inference.
pub struct TrainedDetector {
    /// The model, on [`TrainedDetector::device`].
    pub model: Detector,
    /// The resolved config the weights were trained with (architecture, decoding, image size).
    pub config: ExperimentConfig,
    /// Class names, in class-index order.
    pub classes: Vec<String>,
    /// The inference device.
    pub device: Device,
    /// Checksum of the weights file.
    pub checksum: String,
}

impl TrainedDetector {
    /// Loads the finished detector of folder `dir` (`runs/<exp>/detector`).
    pub fn load(dir: &Path) -> Result<Self> {
        let files = DetectorFiles::new(dir);
        files.require_finished()?;
        // The architecture the weights were trained with, not the current config's.
        let config = ExperimentConfig::load(&files.config())?;
        let classes_file = files.classes();
        let classes: Vec<String> = serde_json::from_str(
            &std::fs::read_to_string(&classes_file).with_context(|| format!("reading {}", classes_file.display()))?,
        )
        .with_context(|| format!("parsing {}: expected a list of class names", classes_file.display()))?;
        let device = crate::backend::device(config.detector.backend, config.seed);
        let model =
            crate::training::load_module(Detector::new(&config.detector, classes.len(), &device), &files.weights())?;
        // The weights as training finished them (a changed or swapped file is refused).
        let checksum = crate::provenance::check(dir, &[], crate::artifacts::MAKE_DETECTOR)?.weights;
        Ok(Self { model, config, classes, device, checksum })
    }

    /// How its head's outputs are decoded, for the images it was trained on.
    pub fn plan(&self) -> HeadPlan {
        let (w, h) = self.image_size();
        HeadPlan::new(&self.config.detector, w as usize, h as usize, self.classes.len())
    }

    /// The image size the detector was trained on, (width, height).
    pub fn image_size(&self) -> (u32, u32) {
        (self.config.dataset.render.width, self.config.dataset.render.height)
    }
}
