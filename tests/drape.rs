//! Runs to rest, judged as GarmentCode's simulator judges a drape
//! (src/runner/drape.rs): the run stops at the first step at rest, and one
//! that cannot come to rest in time is reported failed, saying why.
mod common;
use clothbench::model::Model;
use clothbench::runner::{self, drape::RestCriterion, NoObserver, RunOptions};
use clothbench::scene::CollisionMethod;
use common::*;

fn moving_share(model: &Model, steps: u64) -> f64 {
    let mut t = clothbench::make_technique("cpu", model, CollisionMethod::Exact).unwrap();
    let out = runner::run(model, t.as_mut(), &mut NoObserver, RunOptions::new(steps)).unwrap();
    out.state.v.iter().filter(|v| v.length() > 0.03).count() as f64 / out.state.v.len() as f64
}

#[test]
fn a_run_to_rest_stops_at_the_first_step_under_1_5_percent_moving() {
    let model = Model::build(&load("hang")).unwrap();
    let mut t = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    let opts = RunOptions { until_rest: Some(RestCriterion::garmentcode(0.25)), ..RunOptions::new(20_000) };
    let out = runner::run(&model, t.as_mut(), &mut NoObserver, opts).unwrap();
    let d = out.summary.drape.expect("a run to rest reports its drape");
    assert!(d.converged && !d.failed, "{d:?}");
    assert!(d.step < 20_000 && out.summary.steps == d.step, "{d:?}");
    assert!(d.time_s >= 0.25);
    // The whole run's wall time holds the steps' and the judging between them
    // (judged every step here).
    assert!(d.wall_s > d.wall_s_per_step * d.step as f64 && d.wall_s_per_step > 0.0, "{d:?}");
    // The step before was still moving; the one it stopped at was not.
    assert!(moving_share(&model, d.step) < 0.015);
    assert!(moving_share(&model, d.step - 1) >= 0.015, "it could have stopped a step earlier");
}

#[test]
fn a_drape_that_does_not_rest_in_time_fails_and_says_why() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_clothbench")).args(["run", "hang", "--until-rest", "--steps", "50", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["drape"]["converged"], false);
    assert_eq!(s["drape"]["failed"], true);
    assert!(s["drape"]["reasons"][0].as_str().unwrap().contains("not at rest"), "{}", s["drape"]);
    // Without --until-rest there is no verdict.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_clothbench")).args(["run", "hang", "--steps", "5", "--json"]).output().unwrap();
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(s.get("drape").is_none());
}
