//! `aod dataset generate` (to be written).

use crate::cli::{GenerateArgs, GlobalArgs};

/// Runs `aod dataset generate`.
pub fn run(_global: &GlobalArgs, _args: &GenerateArgs) -> anyhow::Result<()> {
    anyhow::bail!("not written yet")
}
