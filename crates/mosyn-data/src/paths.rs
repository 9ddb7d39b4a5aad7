//! Where the project's data lives: the embedded fixtures and the shared real data beside the checkout.

use std::path::{Path, PathBuf};

/// The workspace root this crate was built in (two levels above its manifest).
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The `fixtures/` folder: `$MOSYN_FIXTURES` if set, else the one in the workspace this crate was built from,
/// else `./fixtures`. `None` if none exists.
pub fn fixtures_dir() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("MOSYN_FIXTURES").map(PathBuf::from),
        Some(workspace_root().join("fixtures")),
        Some(PathBuf::from("fixtures")),
    ];
    candidates.into_iter().flatten().find(|p| p.is_dir())
}

/// The embedded CMU motion-prediction set (`fixtures/cmu`), if present.
pub fn embedded_cmu() -> Option<PathBuf> {
    fixtures_dir().map(|f| f.join("cmu")).filter(|p| p.is_dir())
}

/// [`embedded_cmu`], or an error that says how to point at it: a crate used from outside a mosyn checkout
/// (a registry or a path dependency elsewhere) finds it through `$MOSYN_FIXTURES`.
pub fn require_embedded_cmu() -> crate::Result<PathBuf> {
    embedded_cmu().ok_or_else(|| {
        crate::Error::Usage(
            "the embedded CMU set (fixtures/cmu) is missing: set MOSYN_FIXTURES to a mosyn checkout's fixtures/"
                .into(),
        )
    })
}

/// The shared real-data folder (`../shared/data` from the workspace root, or `$MOSYN_SHARED_DATA`), if present.
/// Tests that need it skip (with a notice) when this is `None`.
pub fn shared_data_dir() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("MOSYN_SHARED_DATA").map(PathBuf::from),
        Some(workspace_root().join("../shared/data")),
    ];
    candidates.into_iter().flatten().find(|p| p.is_dir())
}

/// `shared_data_dir()/sub`, if it exists.
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    shared_data_dir().map(|d| d.join(sub)).filter(|p| p.exists())
}
