//! Technique 2 on the GPU machine: its CUDA step against the cpu reference
//! given t2's own maps, and against t1 on the same maps. Where CUDA (or the
//! wgpu renderer) is not available each test says so and is skipped.
mod common;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use clothbench::technique::{step_from, Control, Technique};
use common::lockstep::*;
use common::*;
use std::sync::Arc;

fn t2(model: &Model) -> Option<Box<dyn Technique>> {
    gpu_technique("t2", model, CollisionMethod::Image)
}

fn available() -> bool {
    t2(&Model::build(&load("hang")).unwrap()).is_some()
}

#[test]
fn t2_takes_each_step_as_the_cpu_reference_does() {
    if !available() {
        return;
    }
    // As t1's lockstep test: contacts from step 188 (drop-sphere), 60
    // (occlusion), 414 (moving-body), 28 (skirt).
    for (scene, steps) in [("drop-sphere", 300), ("occlusion", 400), ("moving-body", 500), ("skirt", 200)] {
        lockstep_of(scene, steps, |m| t2(m).unwrap()).assert_agrees(scene, 0.02, 1e-2);
    }
    // No body: every vertex free, f32 rounding only.
    let l = lockstep_of("hang", 300, |m| t2(m).unwrap());
    eprintln!("lockstep hang: free vertices differ by up to {:.3e} m, {:.3e} m/s", l.max_free.0, l.max_free.1);
    assert!(l.max_free.0 < ROUNDING.0 && l.max_free.1 < ROUNDING.1, "hang: {:?}", l.max_free);
}

/// t1 and t2 run the same arithmetic on the same maps (one renderer): from
/// the same state, one step apart by f32 rounding at most.
#[test]
fn t1_and_t2_agree_to_f32_rounding_on_the_same_maps() {
    if !available() {
        return;
    }
    for (scene, steps) in [("drop-sphere", 300), ("skirt", 100)] {
        let model = Model::build(&load(scene)).unwrap();
        let mut a = t2(&model).unwrap();
        let Some(mut b) = gpu_technique("t1", &model, CollisionMethod::Image) else { return };
        let mut s = model.initial_state();
        let (mut na, mut nb) = (s.clone(), s.clone());
        let (mut ca, mut cb) = Default::default();
        let (mut worst, mut edges, mut contacts) = (0.0f64, 0usize, 0usize);
        let body = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
        let control = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: true };
        for _ in 0..steps {
            step_from(a.as_mut(), &model, &s, &mut na, &control, &mut ca).unwrap();
            step_from(b.as_mut(), &model, &s, &mut nb, &control, &mut cb).unwrap();
            for i in 0..model.vertex_count() {
                let d = (na.x[i] - nb.x[i]).length();
                if ca.body[i].is_some() || cb.body[i].is_some() {
                    contacts += 1;
                    edges += (d > ROUNDING.0) as usize;
                } else {
                    worst = worst.max(d);
                }
            }
            std::mem::swap(&mut s, &mut na);
        }
        eprintln!("t1 vs t2 {scene}: free vertices within {worst:.3e} m; {edges} of {contacts} contact vertex-steps beyond rounding");
        assert!(worst < ROUNDING.0, "{scene}: t1 and t2 differ by {worst:e} m at a free vertex");
        assert!(edges as f64 <= 0.01 * contacts.max(1) as f64, "{scene}: {edges} of {contacts} contact vertex-steps differ");
    }
}

/// The CLI runs t2 and reports the hand-off as its own stage.
#[test]
fn t2_runs_from_the_command_line_with_the_hand_off_as_a_stage() {
    if !available() {
        return;
    }
    let bin = std::env::var("CLOTHBENCH_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_clothbench").to_string());
    let out = std::process::Command::new(bin).args(["run", "moving-body", "--technique", "t2", "--steps", "40", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["technique"], "t2");
    assert_eq!(v["stable"], true);
    let stages: Vec<&str> = v["stage_ms"].as_array().unwrap().iter().map(|p| p[0].as_str().unwrap()).collect();
    for s in ["maps", "map_handoff", "forces", "collision"] {
        assert!(stages.contains(&s), "no {s} in {stages:?}");
    }
    eprintln!("t2 moving-body stage_ms: {}", v["stage_ms"]);
}

/// Batches captured as CUDA graphs give bit for bit the steps launched one
/// kernel at a time, and the capture worked (the device line says so).
#[test]
fn t2_graph_batches_give_the_same_steps_as_single_launches() {
    if !available() {
        return;
    }
    let model = Model::build(&load("drop-sphere")).unwrap();
    let body = Some(Arc::new(model.body.at(0.0)));
    let quiet = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: false };
    let mut batched = t2(&model).unwrap();
    let mut s = model.initial_state();
    clothbench::technique::advance_from(batched.as_mut(), &model, &mut s, 300, &quiet).unwrap();
    assert!(batched.device().contains("as CUDA graphs"), "{}", batched.device());
    let mut single = t2(&model).unwrap();
    let mut r = model.initial_state();
    single.upload(&model, &r).unwrap();
    for _ in 0..300 {
        single.step(&model, &quiet).unwrap();
    }
    single.download(&model, &mut r, &mut Default::default()).unwrap();
    assert_eq!((s.step, r.step), (300, 300));
    assert!(s.x == r.x && s.v == r.v, "graph batches and single launches differ");
}

/// Small cloths in one block-resident launch per batch (t2-block): the same
/// vertex functions in the same order as the per-stage kernels, so the same
/// steps to f32 rounding, on a body (drop-sphere, 32x32) and with seams
/// (skirt); a cloth over the block's 4096 vertices keeps the graphs.
#[test]
fn t2_block_batches_give_the_steps_of_the_per_stage_kernels() {
    if !available() {
        return;
    }
    for scene in ["drop-sphere", "skirt", "hang"] {
        let model = Model::build(&load(scene)).unwrap();
        let body = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
        let quiet = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: false };
        let Ok(mut block) = clothbench::make_technique("t2-block", &model, CollisionMethod::Image) else { panic!("t2 runs but t2-block does not") };
        let mut graph = t2(&model).unwrap();
        let (mut a, mut b) = (model.initial_state(), model.initial_state());
        clothbench::technique::advance_from(block.as_mut(), &model, &mut a, 300, &quiet).unwrap();
        clothbench::technique::advance_from(graph.as_mut(), &model, &mut b, 300, &quiet).unwrap();
        let worst = a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
        let same = a.x.iter().zip(&b.x).filter(|(p, q)| p == q).count();
        eprintln!(
            "t2-block vs t2 {scene} ({} vertices) after 300 steps: worst {worst:.3e} m, {same} positions bit-identical; {}",
            model.vertex_count(),
            block.device()
        );
        if model.vertex_count() <= clothbench::cuda::BLOCK_MAX_VERTICES {
            assert!(block.device().contains("block-resident"), "{}", block.device());
        }
        assert!(worst < 1e-4, "{scene}: t2-block and t2 differ by {worst:e} m");
        assert_eq!(a.seam_closed, b.seam_closed, "{scene}: seams closed differently");
    }
}

/// The tile-resident step (t2-tile, t2-tile-1): from every state of a t2
/// run, one batched step of each against t2's per-stage kernels, within f32
/// rounding (only a vertex on a rounding edge of a contact decision may
/// differ), on drop-sphere with softened springs (velocity modification
/// acts) and on hang (tethers, no body); skirt (seams) keeps the per-stage
/// kernels and says why.
#[test]
fn t2_tile_steps_are_t2_steps_to_f32_rounding() {
    if !available() {
        return;
    }
    let soft = soft_drop_sphere();
    for (scene, loaded) in [("drop-sphere (soft)", soft), ("hang", load("hang"))] {
        let model = Model::build(&loaded).unwrap();
        let body = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
        let control = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: true };
        let mut reference = t2(&model).unwrap();
        let mut tiled: Vec<Box<dyn Technique>> = ["t2-tile", "t2-tile-32", "t2-tile-1"]
            .iter()
            .map(|name| clothbench::make_technique(name, &model, CollisionMethod::Image).unwrap_or_else(|e| panic!("t2 runs but {name} does not: {e}")))
            .collect();
        for t in &tiled {
            assert!(t.device().contains("tile-resident: "), "{}", t.device());
        }
        let steps = 300;
        let differ = batched_lockstep(&model, &model.initial_state(), reference.as_mut(), &mut tiled, steps, &control);
        let vertex_steps = (steps as usize - 1) * model.vertex_count();
        for (t, d) in tiled.iter().zip(&differ) {
            eprintln!(
                "lockstep {} vs t2 on {scene}: {} of {vertex_steps} vertex-steps beyond rounding, up to {:.3e} m, {:.3e} m/s; {}",
                t.name(),
                d.0,
                d.1,
                d.2,
                t.device()
            );
            assert!(d.0 as f64 <= 0.002 * vertex_steps as f64 && d.1 < 1e-2, "{} on {scene}: {d:?}", t.name());
        }
    }
    let skirt = Model::build(&load("skirt")).unwrap();
    let t = clothbench::make_technique("t2-tile", &skirt, CollisionMethod::Image).unwrap();
    assert!(t.device().contains("tile-resident step not used"), "{}", t.device());
}

/// The shared hand-off (t2's own where it can be had, and t2-shared, which
/// requires it, ordered by semaphores; t2-shared-wait, by host waits) hands
/// CUDA the very texels the copy hand-off (t2-copy) does:
/// bit-identical trajectories on a moving body (maps every step) and on a
/// static one, step by step with readbacks and in quiet runs of many steps
/// (where only the ordering keeps the next copy from overwriting planes the
/// last step still reads); its hand-off is a stage of its own.
#[test]
fn t2_shared_and_copy_hand_offs_give_bit_identical_trajectories() {
    if !available() {
        return;
    }
    for scene in ["moving-body", "drop-sphere"] {
        let model = Model::build(&load(scene)).unwrap();
        let copy = clothbench::make_technique("t2-copy", &model, CollisionMethod::Image).unwrap();
        assert!(copy.device().contains("copy hand-off"), "{}", copy.device());
        let mut techniques = vec![copy];
        for name in ["t2", "t2-shared", "t2-shared-wait"] {
            let t = clothbench::make_technique(name, &model, CollisionMethod::Image).unwrap_or_else(|e| panic!("t2 runs but {name} does not: {e}"));
            assert!(t.device().contains("shared hand-off"), "{}", t.device());
            techniques.push(t);
        }
        // Long enough for contacts: the maps decide the trajectories.
        let steps = if scene == "drop-sphere" { 300 } else { 600 };
        let mut states = Vec::new();
        let mut quiet_states = Vec::new();
        for t in techniques.iter_mut() {
            let mut s = model.initial_state();
            let mut contacts = clothbench::collision::Contacts::default();
            let mut touched = 0;
            for k in 0..steps {
                let time = k as f64 * model.sim.dt;
                let control = Control::for_step_at(
                    &Control { body: Some(model.body.at(0.0).into()), body_moved: false, body_velocity: None, record_rays: false, readback: true },
                    &model,
                    time,
                    !model.body.is_static(),
                );
                let mut next = s.clone();
                step_from(t.as_mut(), &model, &s, &mut next, &control, &mut contacts).unwrap();
                touched += contacts.body.iter().filter(|c| c.is_some()).count();
                s = next;
            }
            assert!(touched > 0, "{}: no contacts on {scene} in {steps} steps", t.name());
            let handoff = t.stage_times().0.iter().find(|(s, _)| *s == clothbench::technique::Stage::MapHandoff).map(|(_, secs)| *secs);
            if !model.body.is_static() {
                assert!(handoff.is_some(), "{}: no map hand-off stage on a moving body's step", t.name());
            }
            eprintln!("{} on {scene}: map hand-off {:?} s on the last step; {}", t.name(), handoff, t.device());
            states.push(s);
            // Quiet: one upload, twice the steps, one download.
            let mut q = model.initial_state();
            let quiet = Control { body: Some(model.body.at(0.0).into()), body_moved: false, body_velocity: None, record_rays: false, readback: false };
            clothbench::technique::advance_from(t.as_mut(), &model, &mut q, 2 * steps as u64, &quiet).unwrap();
            quiet_states.push(q);
        }
        for (i, t) in techniques.iter().enumerate().skip(1) {
            for (what, all) in [("stepped", &states), ("quiet", &quiet_states)] {
                let same = all[0].x.iter().zip(&all[i].x).filter(|(a, b)| a == b).count();
                assert_eq!(
                    same,
                    model.vertex_count(),
                    "{scene}, {what}: {} of {} positions differ between t2-copy and {}",
                    model.vertex_count() - same,
                    model.vertex_count(),
                    t.name()
                );
            }
        }
    }
}

/// t2 and each of its ablations reports, records and replays under its
/// own registry name (an ablation never as t2).
/// Issue 45 item 4: where the shared hand-off cannot be had (here a map
/// resolution that is not a multiple of 64), t2 takes the copy and says
/// why in its device line, the run's summary; t2-shared, which requires
/// sharing, is unavailable instead, naming the cause.
#[test]
fn t2_takes_the_copy_and_says_why_where_the_maps_cannot_be_shared() {
    if !available() {
        return;
    }
    let mut loaded = load("drop-sphere");
    loaded.scene.collision.map_resolution = 100;
    let model = Model::build(&loaded).unwrap();
    let t = t2(&model).unwrap();
    eprintln!("t2 at map resolution 100: {}", t.device());
    assert!(t.device().contains("copy hand-off (the shared hand-off is unavailable here: "), "{}", t.device());
    assert!(t.device().contains("multiple of 64"), "{}", t.device());
    let shared = clothbench::make_technique("t2-shared", &model, CollisionMethod::Image).err().expect("t2-shared made at resolution 100");
    assert!(shared.to_string().contains("multiple of 64"), "{shared}");
    let out = clothbench::runner::run(
        &model,
        &mut *clothbench::make_technique("t2", &model, CollisionMethod::Image).unwrap(),
        &mut clothbench::runner::NoObserver,
        clothbench::runner::RunOptions::new(50),
    )
    .unwrap();
    assert!(out.summary.device.contains("the shared hand-off is unavailable here"), "{}", out.summary.device);
}

/// Issue 45 item 5: a garment on the walking body runs to its end on t2,
/// as on t1: the four-gore skirt (tests/common: WALKING_GORE_SKIRT), maps
/// shared every step, stays stable for its 3,000 steps with every seam
/// closed and strain within tau + 1% (H100, 2026-12-24: 0 of 128 pairs
/// open, strain 0.106; the f64 reference's image method blows up on it at
/// step 818, its own fault, docs/results/...-10-walking-gore-skirt/).
#[test]
fn t2_runs_a_skirt_on_the_walking_body_to_its_end_with_every_seam_closed() {
    // Built first, so CI checks the scene loads (it has no CUDA).
    let model = Model::build(&from_text(WALKING_GORE_SKIRT)).unwrap();
    assert!(model.vertex_count() > 2000 && !model.body.is_static(), "{} vertices", model.vertex_count());
    let Some(mut t) = t2(&model) else { return };
    let out = clothbench::runner::run(&model, t.as_mut(), &mut clothbench::runner::NoObserver, clothbench::runner::RunOptions::new(model.sim.steps)).unwrap();
    let s = &out.summary;
    eprintln!(
        "t2 walking gore skirt: {} steps, stable {}, {} of {} pairs open, strain {:.4}; {}",
        s.steps,
        s.stable,
        s.seams_open,
        s.seam_pairs,
        s.final_strain,
        t.device()
    );
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.seams_open, 0, "{} of {} pairs open", s.seams_open, s.seam_pairs);
    assert!(s.final_strain <= model.sim.tau + 0.01, "strain {} at the end", s.final_strain);
}

#[test]
fn every_t2_entry_reports_records_and_replays_under_its_own_name() {
    for spec in clothbench::registry::TECHNIQUES.iter().filter(|t| t.name == "t2" || t.ablation_of == Some("t2")) {
        assert_identity_round_trip(spec.name, "hang");
    }
}

/// One step, written once (issue 33): t2's and t3's per-kernel steps launch
/// the model's step plan, op by op, on every shipped scene they take.
#[test]
fn cuda_steps_launch_the_plan_on_every_shipped_scene() {
    let probe = Model::build(&load("drop-sphere")).unwrap();
    if gpu_technique("t2", &probe, CollisionMethod::Image).is_none() {
        return;
    }
    let mut checked = 0;
    for entry in std::fs::read_dir(clothbench::scene::scenes_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let model = Model::build(&load(&name)).unwrap();
        let control = first_step_control(&model);
        let s = model.initial_state();
        let mut next = s.clone();
        let mut contacts = clothbench::collision::Contacts::default();
        if let Ok(mut t2) = clothbench::cuda_image::new("t2", &model, CollisionMethod::Image, clothbench::cuda_image::Handoff::Copy) {
            step_from(&mut t2, &model, &s, &mut next, &control, &mut contacts).unwrap();
            assert_eq!(t2.launched_ops(), model.step_plan(CollisionMethod::Image).ops.as_slice(), "{name}: t2");
            checked += 1;
        }
        if let Ok(mut t3) = clothbench::cuda_rays::new("t3", &model, CollisionMethod::Rays) {
            step_from(&mut t3, &model, &s, &mut next, &control, &mut contacts).unwrap();
            assert_eq!(t3.launched_ops(), model.step_plan(CollisionMethod::Rays).ops.as_slice(), "{name}: t3");
        }
    }
    assert!(checked >= 10, "{checked} scenes");
}

/// Jacobi velocity modification (issue 45) in the CUDA kernels: on hang (no
/// body, tethers) with its springs softened so the passes act, t2's
/// per-stage kernels, t2-block's one launch a batch and t2-tile's one
/// launch a step (every pass inside the tile) follow the cpu reference's
/// Jacobi passes to f32 rounding over 300 steps.
#[test]
fn t2_runs_jacobi_passes_as_the_cpu_reference_does() {
    if !available() {
        return;
    }
    let mut scene = load("hang");
    scene.scene.simulation.velocity_modification = clothbench::scene::VelocityModification::Jacobi;
    scene.scene.simulation.velocity_passes = 6;
    scene.scene.cloths.iter_mut().for_each(|c| c.stretch *= 0.05);
    let model = Model::build(&scene).unwrap();
    let quiet = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: false };
    let run = |name: &str| {
        let mut t = clothbench::make_technique(name, &model, CollisionMethod::Image).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut s = model.initial_state();
        clothbench::technique::advance_from(t.as_mut(), &model, &mut s, 300, &quiet).unwrap();
        (s, t.device())
    };
    let (reference, _) = run("cpu");
    let moved = reference.x.iter().zip(&model.rest_positions).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    for name in ["t2", "t2-block", "t2-tile"] {
        let (s, device) = run(name);
        assert!(name != "t2-tile" || device.contains("tile-resident: "), "{name}: {device}");
        let worst = s.x.iter().zip(&reference.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
        eprintln!("{name} (jacobi) vs cpu on soft hang after 300 steps: worst {worst:.3e} m (the cloth moved up to {moved:.3} m); {device}");
        assert!(worst < 1e-4, "{name}: {worst:e} m from the reference");
    }
}
