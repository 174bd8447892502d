//! Where the crates' tests find the shared reference data: the `MANUALBOT_DATA` environment
//! variable, else `<repo>/../shared/data` (the same setting the Python tests and benches read).
//!
//! A test whose data is missing says so on stderr (written past libtest's output capture, so it
//! shows in a normal `cargo test` run) and returns; when the `CI` variable is set it fails
//! instead, so a CI run can never pass by skipping.

use std::io::Write;
use std::path::PathBuf;

/// The reference-data folder (it may not exist).
pub fn data_root() -> PathBuf {
    match std::env::var_os("MANUALBOT_DATA") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
    }
}

/// True when running under CI (`CI` set to anything but empty, `0` or `false`).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && !v.eq_ignore_ascii_case("false"))
}

/// `relative` below [`data_root`] if it exists; otherwise reports the skip of `test` and returns
/// `None` (or panics under CI).
pub fn require(relative: &str, test: &str) -> Option<PathBuf> {
    let path = data_root().join(relative);
    if path.exists() {
        return Some(path);
    }
    let msg = format!("{test}: reference data missing at {} (set MANUALBOT_DATA)", path.display());
    if in_ci() {
        panic!("{msg}; CI must run every data test");
    }
    let _ = writeln!(std::io::stderr(), "SKIPPED {msg}");
    None
}
