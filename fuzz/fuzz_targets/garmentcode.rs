#![no_main]
// See clothbench::fuzzing::garmentcode: any bytes must give a pattern or an error, never a panic or a hang.
libfuzzer_sys::fuzz_target!(|data: &[u8]| clothbench::fuzzing::garmentcode(data));
