#![no_main]
// See clothbench::fuzzing::rig: a human rig file's bytes must give a result or an error, never a panic.
libfuzzer_sys::fuzz_target!(|data: &[u8]| clothbench::fuzzing::rig(data));
