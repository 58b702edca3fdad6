#![no_main]
// See clothbench::fuzzing::rrd: any bytes must give a result or an error, never a panic.
libfuzzer_sys::fuzz_target!(|data: &[u8]| clothbench::fuzzing::rrd(data));
