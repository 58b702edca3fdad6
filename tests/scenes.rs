//! Scene files: every shipped scene parses; malformed input gets a message
//! naming file, line and field.
mod common;
use clothbench::model::Model;
use clothbench::scene::{CollisionMethod, LoadedScene, SceneError};
use common::*;
use std::path::Path;

const BASE: &str = r#"description = "base"
[simulation]
dt = 0.001
steps = 10
tau = 0.1
[[cloth]]
name = "a"
grid = [4, 4]
spacing = 0.02
mass = 0.01
stretch = 10.0
shear = 5.0
bend = 1.0
"#;

fn parse(text: &str) -> Result<LoadedScene, SceneError> {
    LoadedScene::from_text("bad", Path::new("scenes/bad.toml"), text)
}

fn expect_error(text: &str, field: &str, line: usize, words: &str) {
    let e = parse(text).expect_err("should be rejected");
    let msg = e.to_string();
    assert_eq!(e.field, field, "{msg}");
    assert_eq!(e.line, Some(line), "{msg}");
    assert!(msg.starts_with(&format!("scenes/bad.toml:{line}: ")), "{msg}");
    assert!(msg.contains(words), "`{msg}` should mention `{words}`");
}

#[test]
fn every_shipped_scene_parses_and_builds() {
    let names: Vec<String> = clothbench::scene::shipped()
        .into_iter()
        .map(|(n, d)| {
            d.unwrap_or_else(|e| panic!("{e}"));
            n
        })
        .collect();
    for want in ["hang", "drop-sphere", "skirt", "occlusion", "moving-body", "self-fold", "stiff"] {
        assert!(names.iter().any(|n| n == want), "missing scene {want}");
        Model::build(&load(want)).unwrap();
    }
}

#[test]
fn base_scene_is_valid() {
    parse(BASE).unwrap();
}

#[test]
fn non_positive_dt_is_rejected_with_its_line() {
    expect_error(&BASE.replace("dt = 0.001", "dt = -0.001"), "simulation.dt", 3, "> 0");
    expect_error(&BASE.replace("dt = 0.001", "dt = 0.0"), "simulation.dt", 3, "> 0");
}

#[test]
fn nan_is_rejected() {
    expect_error(&BASE.replace("dt = 0.001", "dt = nan"), "simulation.dt", 3, "NaN");
}

#[test]
fn negative_mass_is_rejected() {
    expect_error(&BASE.replace("mass = 0.01", "mass = -1.0"), "cloth[0].mass", 10, "mass");
}

#[test]
fn grid_smaller_than_2x2_is_rejected() {
    expect_error(&BASE.replace("grid = [4, 4]", "grid = [1, 4]"), "cloth[0].grid", 8, "2x2");
}

#[test]
fn negative_tau_is_rejected() {
    expect_error(&BASE.replace("tau = 0.1", "tau = -0.1"), "simulation.tau", 5, "tau");
}

#[test]
fn missing_obj_is_rejected() {
    let text = format!("{BASE}[body]\nkind = \"obj\"\npath = \"no/such/body.obj\"\n");
    expect_error(&text, "body.path", 16, "does not exist");
}

#[test]
fn pin_outside_the_grid_is_rejected() {
    let text = BASE.replace("bend = 1.0", "bend = 1.0\npins = [[0, 0], [4, 0]]");
    expect_error(&text, "cloth[0].pins[1]", 14, "inside the 4x4 grid");
}

#[test]
fn unknown_key_and_wrong_type_are_rejected_with_lines() {
    let e = parse(&BASE.replace("tau = 0.1", "tau = 0.1\nwobble = 3")).unwrap_err();
    assert_eq!(e.line, Some(6), "{e}");
    assert!(e.to_string().contains("wobble"), "{e}");
    let e = parse(&BASE.replace("steps = 10", "steps = \"ten\"")).unwrap_err();
    assert_eq!(e.line, Some(4), "{e}");
    let e = parse(&BASE.replace("description = \"base\"\n", "")).unwrap_err();
    assert!(e.to_string().contains("description"), "{e}");
}

#[test]
fn seam_to_an_unknown_cloth_is_rejected() {
    let text = format!("{BASE}[[seam]]\na = {{ cloth = \"a\", edge = \"i0\" }}\nb = {{ cloth = \"zz\", edge = \"i0\" }}\n");
    expect_error(&text, "seam[0].b.cloth", 16, "`zz`");
}

#[test]
fn stages_follow_what_the_scene_needs() {
    use clothbench::technique::{PlannedStage, Stage};
    let stages = |scene: &str, method| -> Vec<PlannedStage> {
        let m = Model::build(&load(scene)).unwrap();
        clothbench::make_technique("cpu", &m, method).unwrap().stages()
    };
    let has = |s: &[PlannedStage], stage: Stage| s.iter().any(|p| p.stage == stage);
    let detail = |s: &[PlannedStage], stage: Stage| s.iter().find(|p| p.stage == stage).and_then(|p| p.detail.clone()).unwrap_or_default();

    let s = stages("hang", CollisionMethod::Image);
    for absent in [Stage::Maps, Stage::Collision, Stage::BodyBvh, Stage::ClothBvh, Stage::Seams, Stage::Response] {
        assert!(!has(&s, absent), "no body in hang, yet {absent}: {s:?}");
    }
    let s = stages("drop-sphere", CollisionMethod::Image);
    assert!(detail(&s, Stage::Maps) == "once" && !has(&s, Stage::ClothBvh), "{s:?}");
    let s = stages("moving-body", CollisionMethod::Image);
    assert_eq!(detail(&s, Stage::Maps), "every step", "{s:?}");
    let s = stages("self-fold", CollisionMethod::Rays);
    assert!(has(&s, Stage::ClothBvh) && detail(&s, Stage::BodyBvh) == "built once", "{s:?}");
    let s = stages("skirt", CollisionMethod::Exact);
    assert!(has(&s, Stage::Seams) && detail(&s, Stage::Collision) == "exact", "{s:?}");
    // The text summaries and recordings show: stage names with their detail.
    assert!(clothbench::technique::describe_stages(&s).contains(&"collision (exact)".to_string()), "{s:?}");
}

#[test]
fn maps_are_made_once_for_a_static_body_and_every_step_for_a_moving_one() {
    use clothbench::collision::Contacts;
    use clothbench::technique::Control;
    use std::sync::Arc;
    for (name, every) in [("drop-sphere", false), ("moving-body", true)] {
        let m = Model::build(&load(name)).unwrap();
        let mut t = clothbench::make_technique("cpu", &m, CollisionMethod::Image).unwrap();
        let (mut s, mut next, mut c) = (m.initial_state(), m.initial_state(), Contacts::default());
        let mut made = 0;
        for k in 0..5 {
            let body = Arc::new(m.body.at((k + 1) as f64 * m.sim.dt));
            let control = Control { body: Some(body.into()), body_moved: every, body_velocity: None, record_rays: false, readback: true };
            clothbench::technique::step_from(t.as_mut(), &m, &s, &mut next, &control, &mut c).unwrap();
            made += c.maps.is_some() as usize;
            std::mem::swap(&mut s, &mut next);
        }
        assert_eq!(made, if every { 5 } else { 1 }, "{name}");
    }
}
