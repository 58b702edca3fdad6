//! The garment leaves the workbench: `run --export-obj` and `export REC
//! --step N` write OBJ files that a renderer or a learning pipeline reads
//! (checked by reloading them with tobj): one group per piece, UVs from the
//! flat pieces, a closed seam one shared vertex, the body posed beside.
mod common;
use common::grid_strip;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Two grid strips 4 cm apart sewn edge to edge with no gravity: the seam
/// closes within the run, and its 9 pairs weld into 9 shared vertices.
fn strips() -> String {
    let (l, r) = (grid_strip("left", [5, 9], 0.02, [-0.1, 0.0, 0.0]), grid_strip("right", [5, 9], 0.02, [0.02, 0.0, 0.0]));
    let seam = "[[seam]]\na = { cloth = \"left\", edge = \"i_max\" }\nb = { cloth = \"right\", edge = \"i0\" }\ntolerance = 0.002\n";
    format!("description = \"two strips sewn edge to edge\"\n[simulation]\ndt = 0.001\nsteps = 400\ngravity = [0.0, 0.0, 0.0]\n{l}{r}{seam}")
}

fn clothbench(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_clothbench")).current_dir(dir).args(args).output().expect("binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-export-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn load_obj(path: &Path) -> Vec<tobj::Model> {
    let (models, _) = tobj::load_obj(path, &tobj::LoadOptions { single_index: false, triangulate: false, ..Default::default() })
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    models
}

#[test]
fn a_sewn_garment_exports_with_a_group_per_piece_uvs_and_its_closed_seam_as_shared_vertices() {
    let dir = temp_dir("strips");
    std::fs::write(dir.join("strips.toml"), strips()).unwrap();
    let out = clothbench(&dir, &["run", "strips.toml", "--json", "--export-obj", "strips.obj", "--mcap", "strips.mcap", "--record-every", "100"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["seams_open"], 0, "the seam closes within the run");
    assert!(!dir.join("strips.body.obj").exists(), "no body, no body OBJ");
    let check = |path: &Path| {
        let models = load_obj(path);
        let names: Vec<&str> = models.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["left", "right"], "{}", path.display());
        // tobj gives each group the vertices its faces use: the 9 welded ones are in both.
        let text = std::fs::read_to_string(path).unwrap();
        assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 2 * 45 - 9, "{}: 9 pairs welded into one vertex each", path.display());
        assert_eq!(text.lines().filter(|l| l.starts_with("vt ")).count(), 2 * 45);
        for m in &models {
            assert_eq!(m.mesh.indices.len(), 3 * 2 * 4 * 8, "{}: {} triangles", path.display(), m.name);
            let uv = &m.mesh.texcoords;
            assert!(!uv.is_empty());
            let (lo, hi) = uv.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &t| (lo.min(t), hi.max(t)));
            assert!(lo >= 0.0 && (hi - 0.16).abs() < 1e-6, "{}: UVs in [{lo}, {hi}], the strip is 0.08 x 0.16 m", path.display());
        }
    };
    check(&dir.join("strips.obj"));
    // The same from the recording, at a recorded step.
    let out = clothbench(&dir, &["export", "strips.mcap", "--step", "400", "--out", "again.obj"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    check(&dir.join("again.obj"));
    let out = clothbench(&dir, &["export", "strips.mcap", "--step", "7", "--out", "none.obj"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--step 7"), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!dir.join("none.obj").exists());
}

#[test]
fn a_garment_on_a_body_exports_the_posed_body_beside_it() {
    let dir = temp_dir("skirt");
    let out = clothbench(&dir, &["run", "skirt", "--steps", "5", "--export-obj", "skirt.obj"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let garment = load_obj(&dir.join("skirt.obj"));
    assert!(garment.len() >= 2 && garment.iter().all(|m| !m.mesh.texcoords.is_empty()));
    let body = load_obj(&dir.join("skirt.body.obj"));
    assert_eq!(body.len(), 1);
    assert_eq!(body[0].name, "body");
    assert!(body[0].mesh.positions.len() > 3 * 100, "a body mesh, {} floats", body[0].mesh.positions.len());
}
