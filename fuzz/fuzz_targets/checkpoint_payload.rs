//! Checkpoint bodies on arbitrary bytes: the input is sealed into a file with a valid
//! header and checksum, so the fuzzer reaches the body parser (scene TOML, counts, arrays)
//! that the checksum guards in the `checkpoint` target. Refused or parsed, never a panic.
#![no_main]
use iisph_core::checkpoint::Checkpoint;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|payload: &[u8]| {
    if let Ok(ck) = Checkpoint::from_bytes("fuzz", &Checkpoint::seal(payload)) {
        assert_eq!(Checkpoint::from_bytes("again", &ck.to_bytes()).as_ref().ok(), Some(&ck));
    }
});
