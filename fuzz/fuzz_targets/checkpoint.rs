//! Checkpoint loading on arbitrary bytes: refused with an error or parsed, never a panic
//! or an allocation the file's size does not justify.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(ck) = iisph_core::checkpoint::Checkpoint::from_bytes("fuzz", data) {
        // A parsed checkpoint writes back to the same bytes.
        assert_eq!(iisph_core::checkpoint::Checkpoint::from_bytes("again", &ck.to_bytes()).as_ref().ok(), Some(&ck));
    }
});
