//! `aod dataset preview` (to be written).

use crate::cli::{GlobalArgs, PreviewArgs};

/// Runs `aod dataset preview`.
pub fn run(_global: &GlobalArgs, _args: &PreviewArgs) -> anyhow::Result<()> {
    anyhow::bail!("not written yet")
}
