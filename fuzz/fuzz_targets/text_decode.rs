//! Fuzz the text layer under every reader (binary and UTF-8 checks) with raw bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mosyn_data::text_from_bytes;

fuzz_target!(|data: &[u8]| {
    let _ = text_from_bytes(data.to_vec());
});
