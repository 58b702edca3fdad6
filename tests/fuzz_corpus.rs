//! The fuzz targets' property on the stable toolchain, in CI: every seed of
//! `fuzz/corpus/<target>/` (the shipped scenes and recordings, small OBJ
//! files, and whatever `cargo fuzz` found and kept) and a fixed number of
//! deterministic mutations of each (bit flips, truncations, repeated and
//! inserted bytes) go through the same entry points as `fuzz/` and must
//! return, never panic. A panicking input is written out so it can be
//! replayed with `cargo +nightly fuzz run <target> <file>`.
mod common;
use common::Lcg;
use std::path::{Path, PathBuf};

const MUTATIONS_PER_SEED: usize = 48;

fn seeds(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus").join(target);
    let mut out: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no seeds in {}", dir.display());
    out
}

fn mutate(seed: &[u8], r: &mut Lcg) -> Vec<u8> {
    let mut b = seed.to_vec();
    let pick = |r: &mut Lcg, n: usize| ((r.next() * 0.5 + 0.5) * n as f64) as usize % n.max(1);
    for _ in 0..1 + pick(r, 4) {
        match pick(r, 5) {
            0 if !b.is_empty() => {
                let i = pick(r, b.len());
                b[i] ^= 1 << pick(r, 8);
            }
            1 if !b.is_empty() => {
                let at = pick(r, b.len());
                b.truncate(at);
            }
            2 if !b.is_empty() => {
                let (i, n) = (pick(r, b.len()), 1 + pick(r, 64));
                let chunk: Vec<u8> = b[i..(i + n).min(b.len())].to_vec();
                let at = pick(r, b.len());
                b.splice(at..at, chunk);
            }
            3 => {
                let at = pick(r, b.len() + 1);
                let junk: Vec<u8> = (0..1 + pick(r, 16)).map(|_| pick(r, 256) as u8).collect();
                b.splice(at..at, junk);
            }
            _ if !b.is_empty() => {
                // An interesting value over a few bytes: 0, 0xff, a big length.
                let i = pick(r, b.len());
                let v = [0u8, 0xff, 0x7f, 0x80][pick(r, 4)];
                for x in b.iter_mut().skip(i).take(1 + pick(r, 8)) {
                    *x = v;
                }
            }
            _ => {}
        }
    }
    b
}

fn check(target: &str, f: fn(&[u8])) {
    let mut r = Lcg(0x5eed ^ target.len() as u64);
    let mut ran = 0;
    for (path, seed) in seeds(target) {
        let mut inputs = vec![seed.clone()];
        inputs.extend((0..MUTATIONS_PER_SEED).map(|_| mutate(&seed, &mut r)));
        for (k, input) in inputs.iter().enumerate() {
            if std::env::var_os("FUZZ_TRACE").is_some() {
                // An abort (an allocation failure) cannot be caught: the last input is on disk.
                std::fs::write(std::env::temp_dir().join(format!("clothbench-fuzz-last-{target}")), input).unwrap();
            }
            if std::panic::catch_unwind(|| f(input)).is_err() {
                let out = std::env::temp_dir().join(format!("clothbench-fuzz-{target}-{k}"));
                std::fs::write(&out, input).unwrap();
                panic!("{target}: input {k} derived from {} panicked; written to {}", path.display(), out.display());
            }
            ran += 1;
        }
    }
    eprintln!("{target}: {ran} inputs, no panic");
}

#[test]
fn scene_parser_never_panics_on_the_corpus_and_its_mutations() {
    check("scene", clothbench::fuzzing::scene);
}

#[test]
fn obj_loader_never_panics_on_the_corpus_and_its_mutations() {
    check("obj", clothbench::fuzzing::obj);
}

#[test]
fn mcap_reader_never_panics_on_the_corpus_and_its_mutations() {
    check("mcap", clothbench::fuzzing::mcap);
}

#[test]
fn rrd_reader_never_panics_on_the_corpus_and_its_mutations() {
    check("rrd", clothbench::fuzzing::rrd);
}

/// Guards the RRD whose Arrow IPC message claimed a 7.6e18-byte body:
/// arrow-ipc's allocation aborted the process (no panic to catch). Now the
/// reader refuses it by name before rerun decodes it.
#[test]
fn rrd_with_an_arrow_ipc_body_longer_than_the_file_is_refused() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/rrd/arrow-ipc-body-length");
    let dir = std::env::temp_dir().join(format!("clothbench-arrow-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("x.rrd");
    std::fs::copy(&path, &file).unwrap();
    let err = clothbench::record::reader::read(&file).err().expect("a corrupt recording is an error");
    let _ = std::fs::remove_dir_all(&dir);
    let msg = err.to_string();
    assert!(msg.contains("Arrow IPC: a message body of") && msg.contains("corrupt"), "{msg}");
}

#[test]
fn bvh_parser_never_panics_on_the_corpus_and_its_mutations() {
    check("bvh", clothbench::fuzzing::bvh);
}

#[test]
fn rig_reader_never_panics_on_the_corpus_and_its_mutations() {
    check("rig", clothbench::fuzzing::rig);
}

#[test]
fn svg_pattern_reader_never_panics_on_the_corpus_and_its_mutations() {
    check("svg", clothbench::fuzzing::svg);
}
