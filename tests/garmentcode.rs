//! GarmentCode sewing patterns as scene garments: every panel a pattern
//! piece placed where the file puts it, every stitch a seam running the
//! way the format runs it, bad files refused naming the JSON path, and a
//! recording that replays without the file.
mod common;
use clothbench::model::{Model, PieceShape};
use common::*;
use glam::{DMat3, DVec3};
use std::path::{Path, PathBuf};
use std::process::Command;

fn clothbench(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_clothbench")).current_dir(dir).args(args).output().expect("binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-gc-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json(path: &str) -> serde_json::Value {
    let p = PathBuf::from(clothbench::scene::scenes_dir()).join("garmentcode").join(path);
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

/// The format's placement, written out from its definition (Maya's
/// intrinsic xyz Euler angles: Rz·Ry·Rx, degrees; cm).
fn placed(panel: &serde_json::Value, corner: usize) -> DVec3 {
    let f = |v: &serde_json::Value, k: usize| v[k].as_f64().unwrap();
    let (rot, tr) = (&panel["rotation"], &panel["translation"]);
    let r = DMat3::from_rotation_z(f(rot, 2).to_radians()) * DMat3::from_rotation_y(f(rot, 1).to_radians()) * DMat3::from_rotation_x(f(rot, 0).to_radians());
    let v = &panel["vertices"][panel["edges"][corner]["endpoints"][0].as_u64().unwrap() as usize];
    (r * DVec3::new(f(v, 0), f(v, 1), 0.0) + DVec3::new(f(tr, 0), f(tr, 1), f(tr, 2))) / 100.0
}

#[test]
fn every_panel_becomes_a_piece_where_the_file_places_it_and_every_stitch_a_seam() {
    for (scene, file) in [("gc-shirt", "shirt_mean_specification.json"), ("gc-skirt", "skirt_2_panels.json"), ("gc-dress", "dress_pencil_specification.json")] {
        let loaded = load(scene);
        let g = json(file);
        let panels = g["pattern"]["panels"].as_object().unwrap();
        assert_eq!(loaded.scene.cloths.len(), panels.len(), "{scene}");
        assert_eq!(loaded.scene.seams.len(), g["pattern"]["stitches"].as_array().unwrap().len(), "{scene}");
        assert!(loaded.scene.garments.is_empty(), "{scene}: a loaded scene holds the pieces, not the garment");
        let text = std::fs::read_to_string(clothbench::scene::resolve(scene)).unwrap();
        let doc: toml::Value = toml::from_str(&text).unwrap();
        let g0 = &doc["garment"][0];
        let offset = DVec3::from_slice(
            &g0.get("offset").map_or(vec![0.0, 0.0, 0.04], |o| o.as_array().unwrap().iter().map(|v| v.as_float().unwrap()).collect::<Vec<_>>()),
        );
        let scale = g0.get("scale").map_or(1.0, |s| s.as_float().unwrap());
        let model = Model::build(&loaded).unwrap();
        for piece in &model.pieces {
            let PieceShape::Pattern { edge_vertices } = &piece.shape else { panic!("{scene}: {} is a pattern piece", piece.name) };
            let panel = &panels[&piece.name];
            let corners = edge_vertices.len();
            for (corner, edge) in edge_vertices.iter().enumerate() {
                // An edge shorter than half the edge length is one vertex: its far corner.
                let at = if edge.len() == 1 { (corner + 1) % corners } else { corner };
                let want = offset + placed(panel, at) * scale;
                let got = model.rest_positions[edge[0] as usize];
                assert!((got - want).length() < 1e-9, "{scene}: {} corner {corner} at {got}, the file puts it at {want}", piece.name);
            }
        }
    }
}

/// The format sews the first edge reversed against the second (the end of
/// one to the start of the other): on the skirt, whose side seams join
/// front and back panels top to top and hem to hem, each pair's two ends
/// start at the same height.
#[test]
fn stitches_run_the_way_the_format_runs_them() {
    let model = Model::build(&load("gc-skirt")).unwrap();
    let x = &model.rest_positions;
    for p in &model.seams {
        let dy = (x[p.a as usize].y - x[p.b as usize].y).abs();
        assert!(dy < 1e-6, "pair ({}, {}) of seam {} starts {dy} m apart in height", p.a, p.b, p.seam);
    }
}

fn refused(dir: &Path, pattern: &str) -> String {
    std::fs::write(dir.join("p.json"), pattern).unwrap();
    let scene = "description = \"bad pattern\"\n[[garment]]\ngarmentcode = \"p.json\"\nstretch = 50.0\ndensity = 0.15\nedge_length = 0.02\n";
    std::fs::write(dir.join("s.toml"), scene).unwrap();
    let _ = std::fs::remove_file(dir.join("out.mcap"));
    let out = clothbench(dir, &["run", "s.toml", "--mcap", "out.mcap"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!dir.join("out.mcap").exists(), "nothing run, nothing written");
    let e = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(e.contains("p.json"), "names the file: {e}");
    e
}

#[test]
fn a_bad_pattern_file_exits_2_naming_the_file_and_the_json_path() {
    let dir = temp_dir("bad");
    let square = |edges: &str| {
        format!(
            r#"{{"pattern": {{"panels": {{"front": {{"translation": [0, 100, 30], "rotation": [0, 0, 0], "vertices": [[0, 0], [20, 0], [20, 20], [0, 20]], "edges": {edges}}}}}, "stitches": STITCHES}}}}"#
        )
    };
    let loop4 = r#"[{"endpoints": [0, 1]}, {"endpoints": [1, 2]}, {"endpoints": [2, 3]}, {"endpoints": [3, 0]}]"#;
    let e = refused(&dir, r#"{"panels": []}"#);
    assert!(e.contains("pattern: expected a GarmentCode pattern"), "{e}");
    let e = refused(&dir, &square(loop4).replace("STITCHES", r#"[[{"panel": "front", "edge": 0}, {"panel": "front", "edge": 7}]]"#));
    assert!(e.contains("pattern.stitches[0][1].edge") && e.contains("out of range"), "{e}");
    let e = refused(&dir, &square(loop4).replace("STITCHES", r#"[[{"panel": "front", "edge": 0}, {"panel": "back", "edge": 2}]]"#));
    assert!(e.contains("pattern.stitches[0][1].panel") && e.contains("\"back\""), "{e}");
    let e = refused(&dir, &square(&loop4.replace("[3, 0]", "[3, 9]")).replace("STITCHES", "[]"));
    assert!(e.contains("pattern.panels.front.edges[3].endpoints[1]"), "{e}");
    // A bow tie: corners 1 and 2 swapped, the outline crosses itself.
    let bow = square(loop4).replace("[[0, 0], [20, 0], [20, 20], [0, 20]]", "[[0, 0], [20, 20], [20, 0], [0, 20]]").replace("STITCHES", "[]");
    let e = refused(&dir, &bow);
    assert!(e.contains("pattern.panels.front") && e.contains("crosses itself"), "{e}");
    let e = refused(
        &dir,
        &square(&loop4.replace(r#"{"endpoints": [1, 2]}"#, r#"{"endpoints": [1, 2], "curvature": {"type": "spline", "params": []}}"#))
            .replace("STITCHES", "[]"),
    );
    assert!(e.contains("pattern.panels.front.edges[1].curvature.type"), "{e}");
}

#[test]
fn a_garment_recording_replays_with_the_pattern_file_gone() {
    let dir = temp_dir("replay");
    let src = PathBuf::from(clothbench::scene::scenes_dir());
    std::fs::copy(src.join("garmentcode/skirt_2_panels.json"), dir.join("skirt.json")).unwrap();
    let scene = std::fs::read_to_string(src.join("gc-skirt.toml")).unwrap().replace("garmentcode/skirt_2_panels.json", "skirt.json");
    std::fs::write(dir.join("gc-skirt.toml"), scene).unwrap();
    let out = clothbench(&dir, &["run", "gc-skirt.toml", "--steps", "20", "--mcap", "r.mcap", "--record-every", "10"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::remove_file(dir.join("skirt.json")).unwrap();
    let out = clothbench(&dir, &["replay", "r.mcap"]);
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
}

/// `scene` on the cpu by `method`, run to rest as GarmentCode's simulator judges it.
fn dress_to_rest(scene: &str, method: clothbench::scene::CollisionMethod) -> (Model, clothbench::runner::RunOutcome) {
    use clothbench::runner::{self, drape::RestCriterion, NoObserver, RunOptions};
    let mut loaded = load(scene);
    loaded.scene.collision.method = method;
    let model = Model::build(&loaded).unwrap();
    let mut t = clothbench::make_technique("cpu", &model, method).unwrap();
    // Judged every 10th step (3 ms): rest is found within 10 steps of where
    // judging every step finds it, for a tenth of the ground truth's cost.
    let opts = RunOptions { until_rest: Some(RestCriterion::garmentcode(model.sim.gravity_from + 0.25)), check_every: 10, ..RunOptions::new(model.sim.steps) };
    let out = runner::run(&model, t.as_mut(), &mut NoObserver, opts).unwrap();
    let s = &out.summary;
    let d = s.drape.clone().unwrap();
    eprintln!(
        "{scene} {method:?}: at rest {} at {:.3} s, seams closed at {:?} s, strain {:.4}, {} inside, {} self-intersections",
        d.converged, d.time_s, s.seams_closed_s, s.final_strain, s.penetrating, s.self_intersections
    );
    assert!(s.stable, "{scene}: {:?}", s.blowup);
    assert!(d.converged && !d.failed, "{scene} {method:?}: {d:?}");
    assert_eq!(s.seams_open, 0, "{scene} {method:?}: {} of {} open", s.seams_open, s.seam_pairs);
    assert!(s.final_strain <= model.sim.tau + 0.01, "{scene} {method:?}: strain {} at rest", s.final_strain);
    assert_eq!(s.penetrating, 0, "{scene} {method:?}: vertices inside the body at rest");
    (model, out)
}

/// The skirt dresses on the cpu by both collision methods: sewn in zero
/// gravity, it falls onto the hips and comes to rest as GarmentCode's
/// simulator judges rest, every seam closed, strain at rest within τ + 1%,
/// nothing inside the body and no self-intersection.
#[test]
fn the_garmentcode_skirt_dresses_to_rest_on_the_cpu_by_exact_and_rays() {
    for method in [clothbench::scene::CollisionMethod::Exact, clothbench::scene::CollisionMethod::Rays] {
        let (_, out) = dress_to_rest("gc-skirt", method);
        assert_eq!(out.summary.self_intersections, 0, "{method:?}");
    }
}

/// The shirt with sleeves dresses on the cpu by exact detection: sewn in
/// zero gravity, its seams closing at the bounded sewing speed (before the
/// bound, unbounded sewing folded it down to the chest and it needed
/// sewing damping), it hangs from the shoulders (its top within 3 cm of
/// where it was sewn) and comes to rest as GarmentCode's simulator judges
/// rest, every seam closed, strain within τ + 1%, nothing inside the body,
/// its self-intersections (layers under the arms) within that simulator's
/// bound. By rays it rests at 5.3 s (17,630 steps, 90 s on 2 cores): that
/// run is in sweeps/garmentcode-scenes.toml, not CI (docs/results/dress.md).
#[test]
fn the_garmentcode_shirt_dresses_to_rest_on_the_cpu_by_exact() {
    let top = |x: &[glam::DVec3]| x.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
    for method in [clothbench::scene::CollisionMethod::Exact] {
        let (model, out) = dress_to_rest("gc-shirt", method);
        let (start, end) = (top(&model.initial_state().x), top(&out.state.x));
        eprintln!("gc-shirt {method:?}: top {start:.3} m sewn, {end:.3} m at rest");
        assert!(start - end < 0.03, "{method:?}: the shirt's top fell from {start:.3} m to {end:.3} m: it does not hang from the shoulders");
    }
}

/// The pencil dress dresses on the cpu by exact detection: its darts and
/// eased waist sewn shut, it settles from 14 cm above the shoulders onto
/// them and comes to rest with every seam closed, strain within τ + 1% (the
/// drop waist stretched round the hips), nothing inside the body and
/// self-intersections within GarmentCode's bound. By rays: in
/// sweeps/garmentcode-scenes.toml. Full size (114 s here): in the tier
/// `cargo test --release -- --ignored`; CI checks its sewing below.
#[test]
#[ignore = "full-size drape to rest (about 2 min on 2 cores): the tier run by `cargo test --release -- --ignored`"]
fn the_garmentcode_dress_dresses_to_rest_on_the_cpu_by_exact() {
    let top = |x: &[glam::DVec3]| x.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
    for method in [clothbench::scene::CollisionMethod::Exact] {
        let (model, out) = dress_to_rest("gc-dress", method);
        let shoulders = 1.46;
        let end = top(&out.state.x);
        eprintln!("gc-dress {method:?}: top {:.3} m sewn, {end:.3} m at rest", top(&model.initial_state().x));
        assert!((end - shoulders).abs() < 0.03, "{method:?}: the dress's top rests at {end:.3} m, not on the shoulders (about {shoulders} m)");
    }
}

/// The pencil dress's sewing, the part of its drape CI checks (the drape
/// to rest is in the tier above): by the end of its zero-gravity sewing
/// every seam is closed, darts and junctions too, by exact detection,
/// nothing inside the body and the run stable, as t1 sews it
/// (tests/t1.rs).
#[test]
fn the_garmentcode_dress_sews_shut_in_zero_gravity_on_the_cpu_by_exact() {
    use clothbench::runner::{self, NoObserver, RunOptions};
    let model = Model::build(&load("gc-dress")).unwrap();
    let steps = (model.sim.gravity_from / model.sim.dt).round() as u64;
    let mut t = clothbench::make_technique("cpu", &model, clothbench::scene::CollisionMethod::Exact).unwrap();
    let out = runner::run(&model, t.as_mut(), &mut NoObserver, RunOptions { check_every: 10, ..RunOptions::new(steps) }).unwrap();
    let s = &out.summary;
    eprintln!("gc-dress sewn by exact: seams closed at {:?} s, {} inside after {steps} steps, strain {:.3}", s.seams_closed_s, s.penetrating, s.final_strain);
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.seams_open, 0, "{} of {} open after {steps} steps", s.seams_open, s.seam_pairs);
    assert_eq!(s.penetrating, 0, "vertices inside the body after the sewing");
}
