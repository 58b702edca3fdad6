#![no_main]
// See clothbench::fuzzing::bvh: a BVH motion's bytes must give a result or an error, never a panic.
libfuzzer_sys::fuzz_target!(|data: &[u8]| clothbench::fuzzing::bvh(data));
