//! Fuzz the expmap-row reader: any input gives `Ok` or `Err`, never a panic; what parses has the declared shape.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mosyn_data::parse_expmap_text;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(rows) = parse_expmap_text(&text) {
        assert!(rows.ncols() >= 6 && (rows.ncols() - 3) % 3 == 0);
        assert!(rows.iter().all(|v| v.is_finite()));
    }
});
