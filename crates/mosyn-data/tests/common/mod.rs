//! Helpers shared by the integration tests: where the data is, and skipping when the shared data is absent.
#![allow(dead_code)]

use std::path::PathBuf;

/// The project's `fixtures/` folder.
pub fn fixtures() -> PathBuf {
    mosyn_data::paths::fixtures_dir().expect("fixtures/ is part of the repository")
}

/// `../shared/data/<sub>`, or `None` after printing a notice that the test is skipped.
pub fn shared(sub: &str) -> Option<PathBuf> {
    let p = mosyn_data::paths::shared_data(sub);
    if p.is_none() {
        notice(&format!("../shared/data/{sub} not found; skipping the part of this test that needs it"));
    }
    p
}

/// All files under `dir` whose names end with `suffix`, sorted.
pub fn files(dir: &std::path::Path, suffix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.to_string_lossy().ends_with(suffix) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Prints a notice that libtest does not capture (it captures only the `print!` family), so a skipped check is
/// visible in every test run.
pub fn notice(message: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "notice: {message}");
}
