//! `aod dataset inspect` (to be written).

use crate::cli::{GlobalArgs, InspectArgs};

/// Runs `aod dataset inspect`.
pub fn run(_global: &GlobalArgs, _args: &InspectArgs) -> anyhow::Result<()> {
    anyhow::bail!("not written yet")
}
