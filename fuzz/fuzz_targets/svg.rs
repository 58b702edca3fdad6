#![no_main]
// See clothbench::fuzzing::svg: an SVG pattern file's bytes must give an outline (and a mesh) or an error, never a panic.
libfuzzer_sys::fuzz_target!(|data: &[u8]| clothbench::fuzzing::svg(data));
