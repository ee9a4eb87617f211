//! Progress bars: drawn on stderr, hidden under `--quiet` or when stderr is not a terminal;
//! a line per epoch or evaluation ([`say`]) either way, but under `--quiet`.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::sync::Mutex;

/// The stage label `aod run` puts before every bar (empty outside it).
static STAGE: Mutex<String> = Mutex::new(String::new());

/// Sets the label shown before every bar from now on (`aod run`'s `[3/9] cache`).
pub fn set_stage(label: &str) {
    *STAGE.lock().unwrap_or_else(|e| e.into_inner()) = label.to_string();
}

/// A bar over `len` items with a short message; hidden when `quiet`.
pub fn bar(len: u64, message: &str, quiet: bool) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(
        Some(len),
        if quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() },
    );
    pb.set_style(
        ProgressStyle::with_template("{prefix}{msg:>10} [{bar:32}] {pos}/{len} {elapsed} eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let stage = STAGE.lock().unwrap_or_else(|e| e.into_inner()).clone();
    if !stage.is_empty() {
        pb.set_prefix(format!("{stage} "));
    }
    pb.set_message(message.to_string());
    pb
}

/// Prints `line` above `pb`; when the bar is hidden because stderr is not a terminal (a log
/// file, CI), prints it to stderr as a plain line: a line per epoch or evaluation whether or not
/// stderr is a terminal, at the default verbosity. Nothing under `quiet`.
pub fn say(pb: &ProgressBar, quiet: bool, line: String) {
    if quiet {
        log::debug!("{line}");
    } else if pb.is_hidden() {
        eprintln!("{line}");
    } else {
        pb.println(line);
    }
}

/// Peak resident memory of this process in MB, for end-of-command summaries (Linux's
/// `VmHWM`; `None` elsewhere).
pub fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
