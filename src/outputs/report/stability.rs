//! The hard cases: what survives, what is caught, what goes wrong.

use super::*;
pub struct StabilityOptions {
    pub techniques: Vec<String>,
    pub out: PathBuf,
    /// Side of the largest cloth case (1024 by default).
    pub big_side: u32,
    pub big_steps: u64,
}

#[derive(Debug, Clone)]
/// One row of stability.csv (columns in field order).
#[derive(serde::Serialize)]
pub struct StabilityRow {
    pub case: String,
    pub technique: String,
    pub outcome: String,
    pub recording_ok: bool,
    pub detail: String,
}

struct Case {
    name: String,
    scene: LoadedScene,
    steps: u64,
    method: Option<CollisionMethod>,
}

fn cases(opts: &StabilityOptions) -> Result<Vec<Case>, ReportError> {
    check_side("--big-side", opts.big_side)?;
    let load = |n: &str| LoadedScene::load(&crate::scene::resolve(n));
    let mut v = Vec::new();
    let stiff = load("stiff")?;
    // Every integrator at the same dt: multiples of the symplectic bound
    // (the leapfrog's too), with no velocity modification, which would
    // otherwise hide a linear instability; forward Euler's own, much lower,
    // bound is said in the detail.
    let stiff_model = Model::build(&stiff)?;
    let bound = stiff_model.stability_bound_for(Integrator::SymplecticEuler);
    for factor in [0.5, 0.9, 1.1, 2.0] {
        for integ in Integrator::ALL {
            let mut s = stiff.clone();
            Overrides { dt: Some(bound * factor), integrator: Some(integ), velocity_passes: Some(0), ..Default::default() }.apply(&mut s.scene)?;
            v.push(Case {
                name: format!("stiff dt={factor}x bound, {}, no velocity modification", integ.name()),
                scene: s,
                steps: (0.5 / (bound * factor)) as u64,
                method: None,
            });
        }
    }
    let mut fast = load("moving-body")?;
    let [_, end, ..] = fast.scene.body.keyframes.as_mut_slice() else {
        return Err(ReportError::Invalid(
            "scenes/moving-body.toml: body.keyframe: expected at least two keyframes (the fast-body case speeds up the second)".into(),
        ));
    };
    end.time = 0.1; // 5.5 m/s into the cloth
                    // Unpinned, so nothing but a detection failure puts the cloth through the
                    // sphere (pinned, the strain limit would pull it through: over-constrained).
    fast.scene.cloths[0].pins.clear();
    for m in [CollisionMethod::Exact, CollisionMethod::Image, CollisionMethod::Rays] {
        v.push(Case { name: format!("fast body ({})", m.name()), scene: fast.clone(), steps: 300, method: Some(m) });
    }
    let occ = load("occlusion")?;
    for m in [CollisionMethod::Exact, CollisionMethod::Image, CollisionMethod::Rays] {
        v.push(Case { name: format!("trapped between arm and torso ({})", m.name()), scene: occ.clone(), steps: 1000, method: Some(m) });
    }
    let hang = load("hang")?;
    for passes in [0, 1, 2, 4, 6, 8, 16, 64] {
        let mut s = hang.clone();
        Overrides { velocity_passes: Some(passes), ..Default::default() }.apply(&mut s.scene)?;
        v.push(Case { name: format!("velocity modification x{passes}"), scene: s, steps: 1500, method: None });
    }
    let big = resized(&load("drop-sphere")?, opts.big_side);
    v.push(Case { name: format!("{0}x{0} cloth on the sphere", opts.big_side), scene: big, steps: opts.big_steps, method: None });
    Ok(v)
}

/// The outcome of one case's run and what it shows.
fn judge_outcome(model: &Model, result: Result<crate::runner::RunOutcome, crate::runner::RunError>) -> (String, String) {
    let out = match result {
        Err(e) => return ("error".into(), e.to_string()),
        Ok(out) => out,
    };
    let s = &out.summary;
    if let Some(b) = &out.blowup {
        ("caught".into(), b.to_string())
    } else if s.penetrating > 0 || s.misses > 0 {
        let detail = format!(
            "{} vertices penetrating at the end (deepest {:.1} mm), {} misses, {} false hits",
            s.penetrating,
            s.max_penetration_m * 1e3,
            s.misses,
            s.false_hits
        );
        ("wrong".into(), detail)
    } else if s.max_strain > model.sim.tau + 0.01 {
        let detail = format!(
            "max strain {:.3} over the super-elasticity limit tau = {} (+0.01), {} velocity-modification passes",
            s.max_strain, model.sim.tau, model.sim.velocity_passes
        );
        ("wrong".into(), detail)
    } else {
        (
            "stable".into(),
            format!("{} steps, max strain {:.3}, {} false hits, {:.3} ms/iteration", s.steps, s.max_strain, s.false_hits, s.ms_per_iteration.median),
        )
    }
}

/// One case on technique `t`, recorded to an MCAP file in `rec_dir` that is read back.
fn run_case(case: &Case, t: &str, rec_dir: &std::path::Path) -> Result<StabilityRow, ReportError> {
    let row = |outcome: &str, detail: String, recording_ok: bool| StabilityRow {
        case: case.name.clone(),
        technique: t.into(),
        outcome: outcome.into(),
        detail,
        recording_ok,
    };
    let default = case.method.unwrap_or(case.scene.scene.collision.method);
    let method = spec(t)?.collision_for(default);
    if case.method.is_some() && method != default {
        return Ok(row("skipped", format!("{t} has no {} collision", default.name()), false));
    }
    let mut scene = case.scene.clone();
    scene.scene.collision.method = method;
    if method != CollisionMethod::Rays {
        scene.scene.collision.self_collision = false;
    }
    let model = Model::build(&scene)?;
    let mut tech = match crate::make_technique(t, &model, method) {
        Ok(x) => x,
        Err(e) => return Ok(row("skipped", e.to_string(), false)),
    };
    let path = rec_dir.join("case.mcap");
    let sink = crate::record::mcap_sink::McapSink::create(&path).map_err(|e| ReportError::Invalid(e.to_string()))?;
    let mut rec = crate::record::Recorder::new(vec![Box::new(sink)], 50, case.steps);
    let result = runner::run(&model, tech.as_mut(), &mut rec, RunOptions::new(case.steps));
    drop(rec);
    let recording_ok = crate::record::reader::read(&path).is_ok_and(|r| !r.steps.is_empty());
    let (outcome, detail) = judge_outcome(&model, result);
    Ok(row(&outcome, detail, recording_ok))
}

pub fn stability(opts: &StabilityOptions, mut progress: impl FnMut(&str)) -> Result<Vec<StabilityRow>, ReportError> {
    ensure_dir(&opts.out)?;
    let mut rows = Vec::new();
    let rec_dir = opts.out.join("recordings-tmp");
    ensure_dir(&rec_dir)?;
    for case in cases(opts)? {
        for t in &opts.techniques {
            progress(&format!("stability {}: {t}", case.name));
            rows.push(run_case(&case, t, &rec_dir)?);
        }
    }
    let _ = std::fs::remove_dir_all(&rec_dir);
    let mut md = String::from("# Stability on hard cases\n\nOutcomes: **stable**; **caught** (a blow-up detected and stopped with a message); **wrong** (ran, but penetration, misses or strain over the limit); **skipped** (with the reason). Every run also wrote an MCAP recording, read back afterwards.\n\n| case | technique | outcome | recording readable | detail |\n|---|---|---|---|---|\n");
    for r in &rows {
        let _ =
            writeln!(md, "| {} | {} | {} | {} | {} |", r.case, r.technique, r.outcome, if r.recording_ok { "yes" } else { "no" }, r.detail.replace('|', "/"));
    }
    let csv = csv_text("", |w| rows.iter().try_for_each(|r| w.serialize(r)))?;
    write_file(&opts.out.join("stability.csv"), &csv)?;
    write_file(&opts.out.join("stability.md"), &md)?;
    Ok(rows)
}
