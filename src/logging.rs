//! Logging set-up: `log` + `env_logger`, warnings by default, `-v` for info, `-vv` for debug.

/// Initialises the logger once; `RUST_LOG` still overrides the level.
pub fn init(verbose: u8, quiet: bool) {
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, _) => "debug",
    };
    let env = env_logger::Env::default().default_filter_or(level);
    // A second init (tests that call `run` twice) is harmless.
    let _ = env_logger::Builder::from_env(env).format_timestamp(None).try_init();
}
