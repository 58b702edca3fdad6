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
/// Wall seconds one input may take (release build, one core).
const SLOW_INPUT_S: f64 = 20.0;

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
            let t0 = std::time::Instant::now();
            let panicked = std::panic::catch_unwind(|| f(input)).is_err();
            // An input that takes this long is a hang in the making (a fuzzed
            // pattern 1e300 cm tall meshed for minutes): a failure too.
            let slow = t0.elapsed().as_secs_f64() > SLOW_INPUT_S;
            if panicked || slow {
                let out = std::env::temp_dir().join(format!("clothbench-fuzz-{target}-{k}"));
                std::fs::write(&out, input).unwrap();
                let what = if panicked { "panicked".to_string() } else { format!("took {:.1} s", t0.elapsed().as_secs_f64()) };
                panic!("{target}: input {k} derived from {} {what}; written to {}", path.display(), out.display());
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

#[test]
fn garmentcode_reader_never_panics_on_the_corpus_and_its_mutations() {
    check("garmentcode", clothbench::fuzzing::garmentcode);
}

#[test]
fn sweep_file_reader_never_panics_on_the_corpus_and_its_mutations() {
    check("sweep", clothbench::fuzzing::sweep);
}

/// Guards the size checks a NaN passed: a panel vertex, or a panel's
/// placement, 1e300 cm away is refused naming the field, at once.
#[test]
fn a_garmentcode_panel_1e300_cm_away_is_refused_at_once() {
    let seed = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/garmentcode/skirt_2_panels.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&seed).unwrap();
    v["pattern"]["panels"]["front"]["vertices"][1][0] = serde_json::json!(1e300);
    let far_vertex = v.to_string();
    let mut v: serde_json::Value = serde_json::from_str(&seed).unwrap();
    v["pattern"]["panels"]["front"]["translation"][0] = serde_json::json!(1e30);
    let far_panel = v.to_string();
    // The seed itself loads (the scene is a valid one: the refusals below are the distance's).
    let dir = std::env::temp_dir().join(format!("clothbench-far-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("far.json"), &seed).unwrap();
    let scene = clothbench::scene::LoadedScene::from_text("far", &dir.join("far.toml"), &clothbench::fuzzing::garment_scene("far.json")).unwrap();
    clothbench::model::Model::build(&scene).unwrap();
    for (text, field) in [(far_vertex, "pattern.panels.front.vertices[1]"), (far_panel, "pattern.panels.front.translation")] {
        let dir = std::env::temp_dir().join(format!("clothbench-far-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("far.json"), &text).unwrap();
        let scene = clothbench::fuzzing::garment_scene("far.json");
        let t0 = std::time::Instant::now();
        let e = clothbench::scene::LoadedScene::from_text("far", &dir.join("far.toml"), &scene).err().expect("refused");
        assert!(t0.elapsed().as_secs_f64() < 5.0);
        assert!(e.to_string().contains("far.json") && e.to_string().contains(field) && e.to_string().contains("m of"), "{e}");
    }
}
