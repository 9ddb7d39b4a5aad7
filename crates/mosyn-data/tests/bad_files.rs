//! The malformed-file corpus (`fixtures/bad/`): every file is refused with the expected message, naming the file
//! and the line; and real files mutated at random thousands of times never make a reader panic.

mod common;

use std::collections::BTreeMap;

use mosyn_data::{Take, parse_bvh, parse_expmap_text, read_bytes};
use rand::{Rng, SeedableRng, rngs::StdRng};

#[derive(serde::Deserialize)]
struct Expected {
    contains: String,
    line: Option<usize>,
}

#[test]
fn every_malformed_file_gets_its_error() {
    let dir = common::fixtures().join("bad");
    let text = std::fs::read_to_string(dir.join("expected.json")).unwrap();
    let cases: BTreeMap<String, Expected> = serde_json::from_str(&text).unwrap();
    assert!(cases.len() >= 20);
    for (name, want) in &cases {
        let path = dir.join(name);
        let err = Take::read(&path, None).expect_err(name).to_string();
        assert!(err.starts_with(&path.display().to_string()), "{name}: the error must name the file: {err}");
        assert!(err.contains(&want.contains), "{name}: expected '{}' in: {err}", want.contains);
        if let Some(line) = want.line {
            let at = format!(": line {line}");
            assert!(
                err.contains(&format!("{at}:")) || err.contains(&format!("{at},")),
                "{name}: expected line {line} in: {err}"
            );
        }
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
    }
}

/// One random mutation: truncate, flip bytes, drop a token, duplicate a span, or insert junk.
fn mutate(rng: &mut StdRng, data: &mut Vec<u8>) {
    if data.is_empty() {
        data.push(b'0');
    }
    let n = data.len();
    match rng.random_range(0..6) {
        0 => data.truncate(rng.random_range(0..n)),
        1 => {
            for _ in 0..rng.random_range(1..8) {
                let i = rng.random_range(0..data.len());
                data[i] ^= 1 << rng.random_range(0..8);
            }
        }
        2 => {
            // Drop the token (run of non-whitespace) around a random position.
            let i = rng.random_range(0..n);
            let s = data[..i].iter().rposition(u8::is_ascii_whitespace).map_or(0, |p| p + 1);
            let e = data[i..].iter().position(u8::is_ascii_whitespace).map_or(n, |p| i + p);
            data.drain(s..e);
        }
        3 => {
            let a = rng.random_range(0..n);
            let b = (a + rng.random_range(1..64)).min(n);
            let span: Vec<u8> = data[a..b].to_vec();
            let at = rng.random_range(0..data.len());
            data.splice(at..at, span);
        }
        4 => {
            let junk: &[&[u8]] = &[
                b"{",
                b"}",
                b"nan",
                b"-inf",
                b"1e999",
                b"JOINT",
                b"End Site",
                b"\n",
                b",",
                b"CHANNELS 6",
                b"\0",
                b"Frames: 99999999999",
            ];
            let at = rng.random_range(0..n);
            let j = junk[rng.random_range(0..junk.len())];
            data.splice(at..at, j.iter().copied());
        }
        _ => {
            let i = rng.random_range(0..n);
            data[i] = rng.random();
        }
    }
}

/// Parses `iterations` mutants of `original` (non-UTF-8 ones with replacement characters); returns how many
/// the parser accepted.
fn never_panics(seed: u64, original: &[u8], iterations: usize, parse: impl Fn(&str) -> bool) -> usize {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut accepted = 0;
    for _ in 0..iterations {
        let mut data = original.to_vec();
        for _ in 0..rng.random_range(1..4) {
            mutate(&mut rng, &mut data);
        }
        if parse(&String::from_utf8_lossy(&data)) {
            accepted += 1;
        }
    }
    accepted
}

#[test]
fn mutated_real_files_never_panic() {
    let bvh_files = ["bvh/cmu_02_01_first120.bvh", "bvh/bandai_walk_normal_001_first60.bvh"];
    for (k, f) in bvh_files.iter().enumerate() {
        let bytes = std::fs::read(common::fixtures().join(f)).unwrap();
        // Keep the files small so thousands of parses stay quick: the hierarchy and 8 frames.
        let text = String::from_utf8(bytes).unwrap();
        let cut: String = text
            .lines()
            .take(text.lines().position(|l| l.starts_with("Frame Time")).unwrap() + 9)
            .collect::<Vec<_>>()
            .join("\n");
        let cut = cut
            .replace(&format!("Frames: {}", if k == 0 { 120 } else { 60 }), "Frames: 8")
            .replace("Frames:\t60", "Frames: 8");
        assert!(parse_bvh(&cut).is_ok(), "{f}: the unmutated cut parses");
        let accepted = never_panics(10 + k as u64, cut.as_bytes(), 5000, |t| parse_bvh(t).is_ok());
        // Most mutants are refused (with an error, not a panic); some (a changed digit) are still valid.
        assert!(accepted > 0 && accepted < 5000, "{f}: {accepted} of 5000 mutants accepted");
    }
    let rows = read_bytes(&common::fixtures().join("cmu/test/walking/walking_1.txt.gz")).unwrap();
    let rows: Vec<u8> = rows.split(|&b| b == b'\n').take(6).collect::<Vec<_>>().join(&b'\n');
    assert!(parse_expmap_text(std::str::from_utf8(&rows).unwrap()).is_ok());
    let accepted = never_panics(20, &rows, 5000, |t| parse_expmap_text(t).is_ok());
    assert!(accepted > 0 && accepted < 5000, "{accepted} of 5000 expmap mutants accepted");
}
