//! Where the crates' tests find the shared reference data: the `MANUALBOT_DATA` environment
//! variable, else `<repo>/../shared/data` (the same setting the Python tests and benches read).
//!
//! A test whose data is missing says so on stderr (written past libtest's output capture, so it
//! shows in a normal `cargo test` run) and returns; when the `CI` variable is set, [`require`]
//! returns a [`MissingData`] error instead, which the test returns (`fn t() -> Result<(),
//! MissingData>` with `?`) so that it fails: a CI run can never pass by skipping.

use std::fmt;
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

/// Reference data a test needs is missing while running under CI.
pub struct MissingData {
    /// The test that needed the data.
    pub test: String,
    /// Where the data should have been.
    pub path: PathBuf,
}

impl fmt::Display for MissingData {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: reference data missing at {} (set MANUALBOT_DATA)", self.test, self.path.display())
    }
}

/// The test harness prints a returned error with `Debug`: the `Display` sentence and why it fails.
impl fmt::Debug for MissingData {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self}; CI must run every data test")
    }
}

impl std::error::Error for MissingData {}

/// `relative` below [`data_root`] if it exists; otherwise reports the skip of `test` and returns
/// `Ok(None)`, or under CI returns the [`MissingData`] error.
pub fn require(relative: &str, test: &str) -> Result<Option<PathBuf>, MissingData> {
    existing(data_root().join(relative), test, in_ci())
}

/// `path` if it exists; else a reported skip (`Ok(None)`), or the error when `ci`.
fn existing(path: PathBuf, test: &str, ci: bool) -> Result<Option<PathBuf>, MissingData> {
    if path.exists() {
        return Ok(Some(path));
    }
    let missing = MissingData { test: test.to_owned(), path };
    if ci {
        return Err(missing);
    }
    let _ = writeln!(std::io::stderr(), "SKIPPED {missing}");
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_data_names_the_test_and_the_path() {
        let m = MissingData { test: "t".into(), path: PathBuf::from("/no/such") };
        assert_eq!(m.to_string(), "t: reference data missing at /no/such (set MANUALBOT_DATA)");
        assert!(format!("{m:?}").ends_with("CI must run every data test"));
    }

    #[test]
    fn missing_data_skips_locally_and_fails_under_ci() {
        let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        assert_eq!(existing(here.clone(), "t", true).unwrap(), Some(here.clone()));
        let gone = here.join("no-such-file");
        assert_eq!(existing(gone.clone(), "t", false).unwrap(), None);
        let err = existing(gone.clone(), "t", true).unwrap_err();
        assert_eq!((err.test.as_str(), err.path), ("t", gone));
    }
}
