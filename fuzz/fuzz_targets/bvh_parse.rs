//! Fuzz the BVH reader: any input gives `Ok` or `Err`, never a panic; what parses writes and re-parses to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mosyn_data::{Precision, parse_bvh, write_bvh};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(bvh) = parse_bvh(&text) {
        let again = parse_bvh(&write_bvh(&bvh, Precision::Shortest)).expect("written BVH parses");
        assert_eq!(again, bvh);
    }
});
