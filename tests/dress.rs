//! `clothbench dress` and what it stands on: GarmentCode's own bodies,
//! Garment-Pattern-Generator's frame placed by the body's waist, panels that
//! start against the body moved out, a dt fitted to the stability bound,
//! and a verdict that fails open seams.
mod common;
use clothbench::model::Model;
use clothbench::scene::LoadedScene;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("clothbench-dress-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn clothbench(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(clothbench_bin()).current_dir(dir).args(args).output().expect("binary runs")
}

fn pattern(file: &str) -> PathBuf {
    clothbench::scene::scenes_dir().join("garmentcode").join(file)
}

/// A scene dressing `pattern` (a path) on `body` (the `[body]` table's lines), no offset given.
fn garment_scene(pattern: &Path, body: &str) -> String {
    format!(
        "description = \"a garment\"\n[simulation]\ndt = 0.0003\nsteps = 10\n[collision]\noffset = 0.003\n[body]\n{body}\n[[garment]]\ngarmentcode = {:?}\nstretch = 60.0\ndensity = 0.15\nedge_length = 0.02\n",
        pattern.display().to_string()
    )
}

fn loaded(text: &str) -> LoadedScene {
    LoadedScene::from_text("test", Path::new("/tmp/test.toml"), text).unwrap_or_else(|e| panic!("{e}"))
}

/// Garment-Pattern-Generator's skirt (its frame's origin 5 cm above the
/// waist) goes to each GarmentCode body's waist with no offset; GarmentCode's
/// own shirt stays exactly where its file puts it.
#[test]
fn the_garment_pattern_generator_frame_is_recognised_and_placed_by_the_waist() {
    for name in ["mean_all", "mean_female", "mean_male"] {
        let scene = loaded(&garment_scene(&pattern("skirt_2_panels.json"), &format!("kind = \"garmentcode\"\nname = \"{name}\"")));
        let waist = clothbench::scene::garmentcode_bodies::find(name).unwrap().waist_level;
        let model = Model::build(&scene).unwrap();
        let top = model.rest_positions.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        assert!((top - waist).abs() < 0.003, "{name}: the skirt's top at {top:.4} m, the waist at {waist:.4} m");
    }
    let scene = loaded(&garment_scene(&pattern("shirt_mean_specification.json"), "kind = \"garmentcode\""));
    let parsed = clothbench::pattern::garmentcode::parse(&std::fs::read_to_string(pattern("shirt_mean_specification.json")).unwrap()).unwrap();
    for (cloth, panel) in scene.scene.cloths.iter().zip(&parsed.panels) {
        assert_eq!(cloth.origin, panel.translation.to_array(), "{}: GarmentCode's frame on its own body is not moved", panel.name);
    }
}

/// The skirt's back panel moved into mean_female so that it starts about 1 cm
/// inside: the model moves it out by what it needs (and says so); a hand-placed
/// piece as deep is still refused, naming its key.
#[test]
fn a_panel_starting_1_cm_inside_the_body_is_moved_out() {
    let dir = temp_dir("inside");
    let inside = sunk_skirt(&dir, 0.01);
    let scene = loaded(&garment_scene(&inside, "kind = \"garmentcode\"\nname = \"mean_female\""));
    let model = Model::build(&scene).unwrap();
    assert_eq!(model.placement_moves.len(), 1, "{:?}", model.placement_moves);
    let m = &model.placement_moves[0];
    assert_eq!(m.piece, "back");
    assert!(m.distance_m > 0.01 && m.distance_m < 0.03, "moved {} m", m.distance_m);
    let pose = model.body.at(0.0);
    let nearest = model.rest_positions.iter().filter_map(|p| pose.query(*p)).map(|q| q.distance).fold(f64::INFINITY, f64::min);
    assert!(nearest >= model.collision.offset, "after the move the nearest vertex is {nearest} m from the body");
    // The same panel as a hand-placed piece: refused, naming the piece and its key.
    let mut hand = scene.clone();
    hand.scene.cloths.iter_mut().for_each(|c| c.garment = None);
    let e = Model::build(&hand).unwrap_err().to_string();
    let back = scene.scene.cloths.iter().position(|c| c.name == "back").unwrap();
    assert!(e.contains(&format!("cloth[{back}].origin")) && e.contains("piece `back`") && e.contains("inside the body"), "{e}");
}

/// skirt_2_panels.json with its back panel moved towards the body until its
/// nearest vertex is about `depth` m inside mean_female; the file's path.
fn sunk_skirt(dir: &Path, depth: f64) -> PathBuf {
    let scene = loaded(&garment_scene(&pattern("skirt_2_panels.json"), "kind = \"garmentcode\"\nname = \"mean_female\""));
    let model = Model::build(&scene).unwrap();
    assert!(model.placement_moves.is_empty(), "the shipped skirt starts clear of mean_female");
    let pose = model.body.at(0.0);
    let back = model.pieces.iter().find(|p| p.name == "back").unwrap();
    let x = &model.rest_positions[back.first as usize..(back.first + back.count) as usize];
    let clearance = x.iter().filter_map(|p| pose.query(*p)).map(|q| q.distance).fold(f64::INFINITY, f64::min);
    // The back panel hangs behind the body (−z): towards it is +z (cm in the file).
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(pattern("skirt_2_panels.json")).unwrap()).unwrap();
    let z = &mut json["pattern"]["panels"]["back"]["translation"][2];
    *z = serde_json::json!(z.as_f64().unwrap() + (clearance + depth) * 100.0);
    let out = dir.join("skirt_sunk.json");
    std::fs::write(&out, json.to_string()).unwrap();
    out
}

/// The garment user's main job in one command: the two-panel skirt dressed
/// on mean_female (its 0.80 m waist is cut for a narrower body than
/// mean_all's 0.84 m) from a back panel that starts 1 cm inside the body:
/// moved out, sewn, at rest with every seam closed, the verdict passed,
/// the OBJ written with its panels and UVs, the body beside it, and the
/// scene it made written and loadable.
#[test]
fn dress_moves_a_sunk_panel_out_and_dresses_the_skirt_and_exports_it() {
    let dir = temp_dir("cli");
    let inside = sunk_skirt(&dir, 0.01);
    let out = clothbench(&dir, &["dress", inside.to_str().unwrap(), "--body", "mean_female", "--json", "--obj", "skirt.obj", "--scene-out", "skirt.toml"]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("panel `back`") && stderr.contains("moved"), "the run says what it moved: {stderr}");
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let d = &summary["drape"];
    assert_eq!(d["converged"], true, "{d}");
    assert_eq!(d["failed"], false, "{d}");
    assert_eq!(d["seams_open"], 0, "{d}");
    assert!(summary["final_strain"].as_f64().unwrap() <= 0.11, "{summary}");
    assert_eq!(summary["placement_moves"][0]["piece"], "back");
    let obj = std::fs::read_to_string(dir.join("skirt.obj")).unwrap();
    assert!(obj.lines().any(|l| l == "g front") && obj.lines().any(|l| l == "g back"), "panel groups");
    assert!(obj.lines().filter(|l| l.starts_with("vt ")).count() > 100, "UVs");
    assert!(dir.join("skirt.body.obj").is_file());
    LoadedScene::load(&dir.join("skirt.toml")).unwrap();
}

/// A GarmentCode body that is not shipped: exit 2, the message listing
/// the ones that are, from a scene and from `dress`, nothing written.
#[test]
fn a_missing_body_name_exits_2_listing_the_shipped_ones() {
    let dir = temp_dir("missing");
    std::fs::write(dir.join("s.toml"), garment_scene(&pattern("shirt_mean_specification.json"), "kind = \"garmentcode\"\nname = \"mean_everyone\"")).unwrap();
    let out = clothbench(&dir, &["run", "s.toml", "--mcap", "r.mcap"]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("body.name") && e.contains("mean_everyone") && e.contains("mean_all, mean_all_apart, mean_all_tpose, mean_female, mean_male"), "{e}");
    let out = clothbench(&dir, &["dress", pattern("shirt_mean_specification.json").to_str().unwrap(), "--body", "mean_everyone", "--obj", "o.obj"]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("--body") && e.contains("mean_all, mean_all_apart, mean_all_tpose, mean_female, mean_male, makehuman"), "{e}");
    assert!(!dir.join("r.mcap").exists() && !dir.join("o.obj").exists(), "nothing written");
}

/// `simulation.fit_dt`: a dt twice the stability bound is lowered to fit and
/// the steps raised to cover the same time; without it, the dt is kept (and warned of).
#[test]
fn a_dt_above_the_stability_bound_is_lowered_to_fit_when_asked() {
    let text = |fit: bool| format!("{}fit_dt = {fit}\n", stiff_sheet());
    let kept = Model::build(&from_text(&text(false))).unwrap();
    let bound = kept.stability_bound();
    assert!(kept.sim.dt > bound && kept.dt_lowered_from.is_none(), "dt {} against the bound {bound}", kept.sim.dt);
    let fitted = Model::build(&from_text(&text(true))).unwrap();
    assert_eq!(fitted.dt_lowered_from, Some(kept.sim.dt));
    assert!(fitted.sim.dt < fitted.stability_bound(), "dt {} against the bound {}", fitted.sim.dt, fitted.stability_bound());
    let (was, now) = (kept.sim.dt * kept.sim.steps as f64, fitted.sim.dt * fitted.sim.steps as f64);
    assert!(now >= was && now < was + fitted.sim.dt, "{was} s simulated became {now} s");
    // And it runs: no blow-up at the fitted dt.
    let (_, out) = run_scene(&from_text(&text(true)), clothbench::scene::CollisionMethod::Exact, fitted.sim.steps);
    assert!(out.summary.stable && out.summary.dt_lowered_from.is_some(), "{:?}", out.summary.blowup);
}

/// A 10×10 sheet of stiff springs at 2 ms, about twice its stability bound,
/// its `[simulation]` table open last.
fn stiff_sheet() -> String {
    "description = \"stiff\"\n[[cloth]]\ngrid = [10, 10]\nspacing = 0.02\nmass = 0.001\nstretch = 200.0\nshear = 50.0\nbend = 5.0\npins = [[0, 9]]\n[simulation]\ndt = 0.002\nsteps = 50\n".into()
}

/// GarmentCode's pencil dress on mean_all: its shoulder seams' ends face
/// each other through the shoulders. With `clear_seam_lines` the whole
/// garment goes up by the least that clears those lines (the summary says
/// how far and how many), every panel by the same; without it, nothing moves.
#[test]
fn clear_seam_lines_lifts_the_pencil_dress_until_its_shoulder_seams_clear_the_body() {
    let plain = loaded(&garment_scene(&pattern("dress_pencil_specification.json"), "kind = \"garmentcode\""));
    let lifted = loaded(&format!("{}clear_seam_lines = true\n", garment_scene(&pattern("dress_pencil_specification.json"), "kind = \"garmentcode\"")));
    let (plain, lifted) = (Model::build(&plain).unwrap(), Model::build(&lifted).unwrap());
    assert!(plain.seam_lifts.is_empty(), "{:?}", plain.seam_lifts);
    assert_eq!(lifted.seam_lifts.len(), 1, "{:?}", lifted.seam_lifts);
    let l = &lifted.seam_lifts[0];
    assert!(l.lift_m >= 0.03 && l.lift_m <= 0.15, "lifted {} m", l.lift_m);
    assert!(l.pairs_through > 0 && l.pairs_cleared > 0 && l.pairs_cleared <= l.pairs_through, "{l:?}");
    let top = |m: &Model| m.rest_positions.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
    assert!((top(&lifted) - top(&plain) - l.lift_m).abs() < 1e-9, "the top went from {} to {} m", top(&plain), top(&lifted));
    // The shoulder seams' pairs (8 and 10) run through the body as given, and no longer lifted.
    let pose = lifted.body.at(0.0);
    let through = |m: &Model| {
        let mut seams: Vec<u32> = m
            .seams
            .iter()
            .filter(|p| {
                let (a, b) = (m.rest_positions[p.a as usize], m.rest_positions[p.b as usize]);
                (1..20).any(|k| pose.query(a.lerp(b, k as f64 / 20.0)).is_some_and(|q| q.distance < 0.0))
            })
            .map(|p| p.seam)
            .collect();
        seams.dedup();
        seams
    };
    let (before, after) = (through(&plain), through(&lifted));
    assert!(before.contains(&8) && before.contains(&10), "seams through the body as given: {before:?}");
    assert!(!after.contains(&8) && !after.contains(&10), "seams through the body lifted: {after:?}");
}

/// A skirt ten steps into its sewing: every open seam is named once, by its
/// two sides, with its open pairs (summing to the run's), its widest gap
/// (the widest of them the run's) and where that gap is (between its two ends).
#[test]
fn each_open_seam_is_named_with_its_open_pairs_widest_gap_and_where() {
    let scene = loaded(&garment_scene(&pattern("skirt_2_panels.json"), "kind = \"garmentcode\""));
    let (model, out) = run_scene(&scene, clothbench::scene::CollisionMethod::Exact, 10);
    let s = &out.summary;
    assert!(s.seams_open > 0, "the skirt closed in 10 steps?");
    assert_eq!(s.open_seam_detail.iter().map(|o| o.open).sum::<usize>(), s.seams_open);
    assert_eq!(s.open_seam_detail.iter().map(|o| o.seam).collect::<Vec<_>>(), s.open_seams);
    let widest = s.open_seam_detail.iter().map(|o| o.gap_m).fold(0.0, f64::max);
    assert_eq!(widest, s.seam_gap_m);
    for o in &s.open_seam_detail {
        let seam = &model.scene.scene.seams[o.seam as usize];
        assert!(o.sides[0].starts_with(&seam.a.cloth) && o.sides[1].starts_with(&seam.b.cloth), "{o:?}");
        let at = glam::DVec3::from(o.at);
        let ends = model.seams.iter().filter(|p| p.seam == o.seam).any(|p| {
            let (a, b) = (out.state.x[p.a as usize], out.state.x[p.b as usize]);
            (a - b).length() == o.gap_m && ((a + b) * 0.5 - at).length() < 1e-12
        });
        let slide = model.seam_slides.iter().any(|sl| sl.seam == o.seam);
        assert!(ends || slide, "seam {}: no open pair {:.4} m wide centred at {:?}", o.seam, o.gap_m, o.at);
    }
}

/// `wrap_round_body` rolls GarmentCode's shirt onto the body before sewing:
/// its four torso halves round the body's centre line, its four sleeve
/// panels round the arms behind them. Rolling keeps lengths (every spring
/// starts within 1% of its flat rest length, as flat), and the seams start
/// much closer: the stitched pairs' mean gap falls under three quarters of
/// the flat start's (0.145 m against 0.218). The hoody's hood halves, rolled round the head, would
/// start through each other once moved out of it: they are left flat and
/// the hoody still builds.
#[test]
fn wrap_round_body_rolls_the_shirt_onto_the_body_unstrained_with_its_seams_closer() {
    let scene = |file: &str, wrap: bool| {
        loaded(&format!(
            "{}clear_seam_lines = true\n{}",
            garment_scene(&pattern(file), "kind = \"garmentcode\""),
            if wrap { "wrap_round_body = true\n" } else { "" }
        ))
    };
    let (flat, rolled) =
        (Model::build(&scene("shirt_mean_specification.json", false)).unwrap(), Model::build(&scene("shirt_mean_specification.json", true)).unwrap());
    assert!(flat.panel_wraps.is_empty(), "{:?}", flat.panel_wraps);
    let about = |about: &str| {
        let mut p: Vec<&str> = rolled.panel_wraps.iter().filter(|w| w.about == about).map(|w| w.piece.as_str()).collect();
        p.sort();
        p
    };
    assert_eq!(about("the body's centre line"), ["left_btorso", "left_ftorso", "right_btorso", "right_ftorso"], "{:?}", rolled.panel_wraps);
    assert_eq!(about("the limb behind it"), ["left_sleeve_b", "left_sleeve_f", "right_sleeve_b", "right_sleeve_f"], "{:?}", rolled.panel_wraps);
    let strain = |m: &Model| {
        m.springs.iter().map(|s| ((m.rest_positions[s.i as usize] - m.rest_positions[s.j as usize]).length() / s.rest - 1.0).abs()).fold(0.0, f64::max)
    };
    assert!(strain(&flat) < 1e-6, "flat starts strained: {}", strain(&flat));
    assert!(strain(&rolled) < 0.01, "rolled starts strained: {}", strain(&rolled));
    let gap =
        |m: &Model| m.seams.iter().map(|p| (m.rest_positions[p.a as usize] - m.rest_positions[p.b as usize]).length()).sum::<f64>() / m.seams.len() as f64;
    eprintln!("shirt: mean seam gap flat {:.4} m, rolled {:.4} m; largest start strain rolled {:.5}", gap(&flat), gap(&rolled), strain(&rolled));
    assert!(gap(&rolled) < gap(&flat) * 0.75, "mean seam gap flat {:.3} m, rolled {:.3} m", gap(&flat), gap(&rolled));
    let hoody = Model::build(&scene("hoody_mean_specification.json", true)).unwrap_or_else(|e| panic!("{e}"));
    let rolled: Vec<&str> = hoody.panel_wraps.iter().map(|w| w.piece.as_str()).collect();
    assert!(rolled.contains(&"left_ftorso") && !rolled.contains(&"left_hood") && !rolled.contains(&"right_hood"), "{rolled:?}");
}

/// Regression (issue 44): GarmentCode's own shirt on its own body, with
/// `dress`'s defaults and nothing else. Sewn from flat (placed as given, or
/// lifted only) its underarm seams stayed 8-10 cm open; rolled onto the body
/// and with junctions closing at 6 mm it comes to rest with every seam
/// closed, within the strain limit, and passes the verdict.
#[test]
fn garmentcodes_shirt_dresses_on_mean_all_with_dress_defaults() {
    let dir = temp_dir("shirt");
    let out = clothbench(&dir, &["dress", pattern("shirt_mean_specification.json").to_str().unwrap(), "--json", "--max-time", "3", "--obj", "shirt.obj"]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let d = &summary["drape"];
    assert_eq!((&d["converged"], &d["failed"], &d["seams_open"]), (&serde_json::json!(true), &serde_json::json!(false), &serde_json::json!(0)), "{d}");
    assert!(summary["final_strain"].as_f64().unwrap() <= 0.101, "{summary}");
    assert_eq!(summary["panel_wraps"].as_array().map(Vec::len), Some(8), "{}", summary["panel_wraps"]);
}

/// Regression (issue 44): a sampled design's back sleeve, rolled round its
/// arm, ended 5.4 mm inside the armpit after it was moved out, and the
/// design was refused at load. Such a panel is left flat (moved clear as
/// before) and the rest of the garment stays rolled.
#[test]
fn a_rolled_panel_that_cannot_be_moved_clear_of_the_body_is_left_flat() {
    let design = clothbench::scene::scenes_dir().join("../docs/results/garmentcode-sample/straight/design_44_031_specification.json");
    let text = format!("{}clear_seam_lines = true\nwrap_round_body = true\n", garment_scene(&design, "kind = \"garmentcode\""));
    let model = Model::build(&loaded(&text)).unwrap_or_else(|e| panic!("{e}"));
    let rolled: Vec<&str> = model.panel_wraps.iter().map(|w| w.piece.as_str()).collect();
    assert!(!rolled.contains(&"left_sleeve_b"), "{rolled:?}");
    assert!(rolled.len() >= 4, "the rest stays rolled: {rolled:?}");
}

/// Regression: a garment's own numbers were checked only once copied into
/// its seams and pieces, so a bad `junction_tolerance` was refused as
/// `seam[0].junction_tolerance`, a key the scene does not have. Each is now
/// refused naming the garment's key, the value and what was expected.
#[test]
fn a_bad_number_of_a_garment_is_refused_naming_the_garments_key() {
    let base = garment_scene(&pattern("skirt_2_panels.json"), "kind = \"garmentcode\"");
    for (line, field, expected) in [
        ("junction_tolerance = -0.01\n", "garment[0].junction_tolerance", "expected a junction tolerance in metres > 0, got -0.01"),
        ("seam_tolerance = 0.0\n", "garment[0].seam_tolerance", "expected a seam tolerance in metres > 0, got 0"),
        ("seam_stiffness = nan\n", "garment[0].seam_stiffness", "expected a seam stiffness in N/m > 0, got NaN"),
        ("bend = -1.0\n", "garment[0].bend", "expected a bend stiffness in N/m >= 0, got -1"),
    ] {
        let e = LoadedScene::from_text("test", Path::new("/tmp/test.toml"), &format!("{base}{line}")).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(expected) && e.contains("/tmp/test.toml"), "{line}: {e}");
    }
    let text = base.replace("stretch = 60.0", "stretch = -60.0");
    let e = LoadedScene::from_text("test", Path::new("/tmp/test.toml"), &text).unwrap_err().to_string();
    assert!(e.contains("garment[0].stretch") && e.contains("got -60"), "{e}");
}

/// Regression: GarmentCode joins curves through edges of 0.7-10 mm (here
/// the shoulder's 0.7 mm seam between two torso panels); each got a
/// boundary step of its own, a sliver of 1/50 of a vertex's mass, so
/// `fit_dt` lowered dt from 0.3 ms to 0.075 ms (stability bound 9.4e-5 s).
/// A short edge is now one vertex, a seam of two short edges one pair.
#[test]
fn garmentcodes_short_joining_edges_do_not_lower_the_stability_bound() {
    let design = clothbench::scene::scenes_dir().join("../docs/results/garmentcode-sample/straight/design_44_039_specification.json");
    let model = Model::build(&loaded(&garment_scene(&design, "kind = \"garmentcode\""))).unwrap_or_else(|e| panic!("{e}"));
    let bound = model.stability_bound();
    assert!(bound > 2.0e-4, "stability bound {bound} s");
    let shortest = model.springs.iter().map(|s| s.rest).fold(f64::INFINITY, f64::min);
    assert!(shortest > 0.002, "a spring of {shortest} m");
}

/// Regression: a vertex at a slit's tip (design_44_032's godets) or on a
/// cuff 1.1 mm tall (design_44_025) stands for 1/20-1/100 of a regular
/// vertex's area; its springs set the stability bound, and `fit_dt`
/// lowered dt to 0.077 and 0.041 ms. With `pattern.mass_floor` (0.2 of a
/// regular vertex's mass, the default) both keep the scene's 0.3 ms, for
/// 0.1 % (032) and 1.5 % (025: its four cuffs are floored whole) more mass;
/// 0 gives the old bound back.
#[test]
fn slivers_at_slit_tips_and_thin_cuffs_keep_the_scenes_dt() {
    for (design, body) in [("straight/design_44_032", "kind = \"garmentcode\""), ("apart/design_44_025", "kind = \"garmentcode\"\nname = \"mean_all_apart\"")] {
        let path = clothbench::scene::scenes_dir().join(format!("../docs/results/garmentcode-sample/{design}_specification.json"));
        let floored = Model::build(&loaded(&garment_scene(&path, body))).unwrap_or_else(|e| panic!("{design}: {e}"));
        assert!(floored.stability_bound() > 0.3e-3, "{design}: bound {} s", floored.stability_bound());
        let mut exact = loaded(&garment_scene(&path, body));
        exact.scene.cloths.iter_mut().for_each(|c| c.pattern.as_mut().unwrap().mass_floor = 0.0);
        let exact = Model::build(&exact).unwrap_or_else(|e| panic!("{design}: {e}"));
        assert!(exact.stability_bound() < 1.0e-4, "{design}: without the floor, bound {} s", exact.stability_bound());
        let (m0, m1): (f64, f64) = (exact.mass.iter().sum(), floored.mass.iter().sum());
        assert!(m1 / m0 - 1.0 < 0.02, "{design}: the floor adds {:.2} % of the mass", 100.0 * (m1 / m0 - 1.0));
    }
}
