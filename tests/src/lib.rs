//! Cross-crate tests of fpr live in `tests/tests/`; this library only locates
//! the repository's files for them.

use std::path::PathBuf;

/// Absolute path of a file of the repository's `robots/` directory.
pub fn robot_path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("robots")
        .join(file)
}
