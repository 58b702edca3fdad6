#![no_main]
// See clothbench::fuzzing::sweep: any bytes must give a sweep or an error, never a panic or a hang.
libfuzzer_sys::fuzz_target!(|data: &[u8]| clothbench::fuzzing::sweep(data));
