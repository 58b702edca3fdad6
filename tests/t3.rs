//! Technique 3 on the GPU machine: its CUDA step with ray-cast collision
//! over device BVHs against the `cpu --collision rays` reference, in
//! lockstep and over whole runs; occlusion without misses; cloth-cloth on
//! self-fold. Where CUDA is not available each test says so and is skipped.
mod common;
use clothbench::collision::Contacts;
use clothbench::model::Model;
use clothbench::runner::{self, NoObserver, RunOptions};
use clothbench::scene::CollisionMethod;
use clothbench::technique::{step_from, Control, Technique};
use common::lockstep::*;
use common::*;
use std::sync::Arc;

fn t3(model: &Model) -> Option<Box<dyn Technique>> {
    gpu_technique("t3", model, CollisionMethod::Rays)
}

fn available() -> bool {
    t3(&Model::build(&load("drop-sphere")).unwrap()).is_some()
}

/// One step at a time from the reference's state: free vertices to f32
/// rounding; contact vertices too but for those on an f32 decision edge.
#[test]
fn t3_takes_each_step_as_the_cpu_ray_reference_does() {
    if !available() {
        return;
    }
    // human-walk too: its whole run parts from the reference by 4x the f32
    // floor (t3_trajectories_follow_the_cpu_ray_reference); in lockstep a
    // step that differs beyond rounding (the skinned body, its velocity, the
    // seams' closing) shows here, where chaos cannot.
    for (scene, steps) in [("drop-sphere", 320), ("occlusion", 300), ("moving-body", 520), ("self-fold", 900), ("human-walk", 300)] {
        lockstep_with(scene, steps, CollisionMethod::Rays, |m| t3(m).unwrap()).assert_agrees(scene, 0.02, 1e-2);
    }
}

/// Whole runs, t3 and the reference each on its own. Once contacts begin a
/// run is chaotic: one f32 rounding flips a contact decision and the rest
/// follows. The bound is measured, not guessed: the f64 reference with its
/// state rounded to f32 after every step, and its moving body as t3 has it
/// (common::F32Rounded::with_f32_body: the walking human skinned by t3's
/// own f32 skinning, its velocity their f32 difference) parts from itself
/// by mean 1.7 mm, worst 11.9 mm on drop-sphere after 600 steps (dev
/// machine; t3 on the H100: 2.2 mm and 14.6 mm, which failed the old fixed
/// 2 mm); on human-walk the f32 body makes it 1.8e-5 m where the state's
/// rounding alone gave 1.9e-6 m (t3 on the H200: 1.08e-4 m). t3's mean
/// distance must stay within 3x that floor (plus 0.1 mm where the floor is
/// near 0, before contacts).
#[test]
fn t3_trajectories_follow_the_cpu_ray_reference() {
    if !available() {
        return;
    }
    // human-walk: the body skinned on the device (skin_body), its velocity
    // from the skinned positions; its seams close on a step f32 and f64 may
    // see differently, so whole runs, not lockstep.
    for (scene, steps) in [("drop-sphere", 600), ("occlusion", 400), ("moving-body", 700), ("self-fold", 1000), ("human-walk", 400)] {
        let model = Model::build(&load(scene)).unwrap();
        let run = |t: &mut dyn clothbench::technique::Technique| runner::run(&model, t, &mut NoObserver, RunOptions::new(steps)).unwrap();
        let a = run(clothbench::make_technique("cpu", &model, CollisionMethod::Rays).unwrap().as_mut());
        let floor = run(&mut F32Rounded::with_f32_body(clothbench::make_technique("cpu", &model, CollisionMethod::Rays).unwrap()));
        let mut gpu = t3(&model).unwrap();
        let b = run(gpu.as_mut());
        assert!(b.summary.stable, "{scene}: t3 blew up: {:?}", b.blowup);
        let (mean, worst) = distances(&a.state, &b.state);
        let (floor_mean, floor_worst) = distances(&a.state, &floor.state);
        eprintln!(
            "t3 vs cpu rays {scene} after {steps} steps: mean {mean:.3e} m, worst {worst:.3e} m; the reference rounded to f32: mean {floor_mean:.3e} m, worst {floor_worst:.3e} m; device: {}",
            gpu.device()
        );
        assert!(mean <= 3.0 * floor_mean + 1e-4, "{scene}: mean distance {mean:e} m, over 3x the f32 floor {floor_mean:e} m");
    }
}

/// Issue 46 item 4: moving bodies over their whole runs, past the 700 steps
/// the trajectory test covers (on the H200 the shipped moving-body ended
/// with 91 vertices inside the sphere where the reference has none, and the
/// sheet fell off the sliding sphere). The reference with t3's own detection
/// header follows the reference on both (tests/ray_contacts.rs), so what
/// parts here is on the device. Lockstep over the whole run (each step from
/// the reference's state) and the whole run on its own, every figure printed
/// before any is judged: lockstep passing where the whole run fails says the
/// device's state between steps (a refit tree, the body's velocity) is wrong.
/// H200, binaries of 6d4d76f (recovery along the nearest point's direction):
/// lockstep 71 of 61,828 and 20 of 662,517 contact vertex-steps beyond
/// rounding; whole runs none inside on either, the sliding sphere 1.5e-5 m
/// from the reference, moving-body 7.2e-2 m, where the reference with its
/// body in f32 parts from itself by 7.6e-2 m (with only its state in f32,
/// 1.9e-2 m: that floor was too low for a body this chaotic).
#[test]
fn t3_follows_the_reference_over_whole_runs_of_moving_bodies() {
    if !available() {
        return;
    }
    let mut failures = Vec::new();
    for (loaded, steps) in [(load("moving-body"), 1500u64), (from_text(SLIDING_SPHERE), 1700)] {
        let scene = loaded.name.clone();
        let lockstep = lockstep_on(&loaded, steps, CollisionMethod::Rays, |m| t3(m).unwrap());
        let model = Model::build(&loaded).unwrap();
        let run = |t: &mut dyn Technique| runner::run(&model, t, &mut NoObserver, RunOptions::new(steps)).unwrap();
        let a = run(clothbench::make_technique("cpu", &model, CollisionMethod::Rays).unwrap().as_mut());
        let floor = run(&mut F32Rounded::with_f32_body(clothbench::make_technique("cpu", &model, CollisionMethod::Rays).unwrap()));
        let b = run(t3(&model).unwrap().as_mut());
        let mean_of = |x: &[glam::DVec3]| x.iter().copied().sum::<glam::DVec3>() / x.len() as f64;
        let ((mean, worst), (floor_mean, _)) = (distances(&a.state, &b.state), distances(&a.state, &floor.state));
        eprintln!(
            "{scene}, {steps} steps: lockstep {lockstep:?}; whole runs: cpu rays {} inside, strain {:.4}, mean {:.4}; t3 {} inside, strain {:.4}, mean {:.4}, stable {}; apart by mean {mean:.3e} m, worst {worst:.3e} m, the f32 floor {floor_mean:.3e} m",
            a.summary.penetrating,
            a.summary.max_strain,
            mean_of(&a.state.x),
            b.summary.penetrating,
            b.summary.max_strain,
            mean_of(&b.state.x),
            b.summary.stable
        );
        // A free vertex's velocity differs by its position's difference over
        // dt where the passes move it (moving-body stretches the sheet to
        // strain 0.41: 2e-6 m, 2e-3 m/s on the H200).
        let l = &lockstep;
        let free_speed = ROUNDING.0 / model.sim.dt;
        if l.max_free.0 >= ROUNDING.0 || l.max_free.1 >= free_speed || l.contact_edge_cases as f64 > 0.02 * l.contact_vertex_steps as f64 {
            failures.push(format!("{scene}: lockstep beyond rounding"));
        }
        if !b.summary.stable || b.summary.penetrating > a.summary.penetrating + 2 {
            failures.push(format!("{scene}: t3 ends with {} inside, the reference {}", b.summary.penetrating, a.summary.penetrating));
        }
        if mean > 3.0 * floor_mean + 1e-4 {
            failures.push(format!("{scene}: mean distance {mean:e} m, over 3x the f32 floor {floor_mean:e} m"));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// Occlusion: an arm in front of the torso hides it from image-space maps;
/// rays see it. t3 misses (judged by the exact ground truth) no more than
/// the ray reference does, and fewer than t1/t2 where those run.
#[test]
fn t3_reports_no_misses_on_occlusion_where_image_space_does() {
    if !available() {
        return;
    }
    let model = Model::build(&load("occlusion")).unwrap();
    let run = |name: &str, method| {
        let mut t = gpu_technique(name, &model, method)?;
        let mut opts = RunOptions::new(600);
        opts.check_every = 1;
        Some(runner::run(&model, t.as_mut(), &mut NoObserver, opts).unwrap().summary)
    };
    let t3 = run("t3", CollisionMethod::Rays).unwrap();
    let reference = run("cpu", CollisionMethod::Rays).unwrap();
    eprintln!("occlusion misses (vertex-steps): t3 {}, cpu rays {}", t3.misses, reference.misses);
    assert!(t3.misses <= reference.misses + reference.misses / 10 + 2, "t3 {} vs reference {}", t3.misses, reference.misses);
    for name in ["t1", "t2"] {
        match run(name, CollisionMethod::Image) {
            Some(s) => {
                eprintln!("occlusion misses: {name} {}", s.misses);
                assert!(s.misses > 0, "{name} reported no misses: the scene no longer tests occlusion");
                assert!(t3.misses < s.misses, "t3 {} vs {name} {}", t3.misses, s.misses);
            }
            None => {} // gpu_technique said SKIPPED (or, with CLOTHBENCH_REQUIRE_GPU=1, failed)
        }
    }
}

/// Self-fold: cloth-cloth hits occur, and the cloth passes through itself no
/// earlier and no more than the ray method itself does. The f64 reference
/// is not free of crossings either: vertex rays keep one contact per vertex,
/// and at step 465 a vertex within the offset of a triangle other than its
/// contact's, and edges crossing edges (which no vertex ray sees), let the
/// landed fold through (17 edges through triangles at step 1500; the old
/// bound of 0, which t3 failed with 54, the reference fails too). After the
/// first crossing the count is chaotic (gravity changed by 1e-6 of itself:
/// 16 to 45): t3's worst must stay within 3x the worse of the reference's
/// and the f32-rounded reference's, plus 10, and its first crossing not
/// come 50 steps before theirs.
#[test]
fn t3_self_fold_collides_cloth_with_cloth_without_passing_through() {
    if !available() {
        return;
    }
    let model = Model::build(&load("self-fold")).unwrap();
    let crossings = |t: &mut dyn clothbench::technique::Technique| {
        let mut opts = RunOptions::new(1500);
        opts.check_every = 10;
        let out = runner::run(&model, t, &mut NoObserver, opts).unwrap();
        assert!(!out.history.is_empty() && out.history.iter().all(|m| m.self_intersections.is_some()), "self-intersections not counted");
        let worst = out.history.iter().filter_map(|m| m.self_intersections).max().unwrap_or(0);
        let first = out.history.iter().find(|m| m.self_intersections.unwrap_or(0) > 0).map_or(u64::MAX, |m| m.step);
        (worst, first, out)
    };
    let (ref_worst, ref_first, _) = crossings(clothbench::make_technique("cpu", &model, CollisionMethod::Rays).unwrap().as_mut());
    let (floor_worst, floor_first, _) = crossings(&mut F32Rounded::new(clothbench::make_technique("cpu", &model, CollisionMethod::Rays).unwrap()));
    let mut t = t3(&model).unwrap();
    let (worst, first, out) = crossings(t.as_mut());
    eprintln!(
        "self-fold: t3 at most {worst} edges through triangles, first at step {first}, {} at the end; cpu rays {ref_worst} (first {ref_first}), rounded to f32 {floor_worst} (first {floor_first}); {}",
        out.summary.self_intersections,
        t.device()
    );
    let bound = 3 * ref_worst.max(floor_worst) + 10;
    assert!(worst <= bound, "t3 let the cloth through itself at {worst} edges, over {bound}");
    assert!(first.saturating_add(50) >= ref_first.min(floor_first), "t3 first crossed at step {first}, the reference at {ref_first}");
    // Cloth-cloth hits: step from the end state with readback and count them.
    let mut s = out.state.clone();
    let mut next = s.clone();
    let mut cloth_hits = 0;
    let body = Some(Arc::new(model.body.at(0.0)));
    let control = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: true, readback: true };
    let mut contacts = Contacts::default();
    let mut rays = 0;
    for _ in 0..20 {
        step_from(t.as_mut(), &model, &s, &mut next, &control, &mut contacts).unwrap();
        cloth_hits += contacts.cloth.iter().filter(|c| c.is_some()).count();
        rays += contacts.rays.len();
        std::mem::swap(&mut s, &mut next);
    }
    eprintln!("self-fold: {cloth_hits} cloth-cloth contacts over 20 steps, {rays} rays logged");
    assert!(cloth_hits > 0, "no cloth-cloth contact on self-fold");
    assert!(rays > 0, "no rays logged on recorded steps");
}

/// Issue 46 items 1 and 2 on t3: the proximity contact on the device
/// (src/backends/cuda_rays/proximity.rs). self-fold with rays and proximity
/// has no crossing at any checked step on the cpu (tests/self_contact.rs);
/// on t3 neither, in whole runs with graph batches; the run reports the
/// contact's counts and its stage; and the T-shirt, run to rest, ends with
/// at most 20 crossings. Every figure printed before any is judged.
#[test]
fn t3_proximity_keeps_the_self_fold_and_the_tshirt_from_passing_through_themselves() {
    if !available() {
        return;
    }
    let mut failures = Vec::new();
    for (scene, steps) in [("self-fold", 1500u64), ("tshirt", 3000)] {
        let mut loaded = load(scene);
        loaded.scene.collision.self_contact = clothbench::scene::SelfContact::Proximity;
        let model = Model::build(&loaded).unwrap();
        let mut t = t3(&model).unwrap();
        let mut opts = RunOptions::new(steps);
        opts.check_every = 10;
        let out = runner::run(&model, t.as_mut(), &mut NoObserver, opts).unwrap();
        let counted: Vec<(u64, usize)> = out.history.iter().filter_map(|m| m.self_intersections.map(|n| (m.step, n))).collect();
        let worst = counted.iter().map(|c| c.1).max().unwrap_or(0);
        let s = &out.summary;
        let stage_ms = s.stage_ms.iter().find(|(k, _)| *k == clothbench::technique::Stage::SelfContact).map(|(_, v)| *v);
        eprintln!(
            "t3 {scene} with proximity, {steps} steps: crossings at {} checked steps, at most {worst}, {} at the end; counts {:?}; strain {:.4}, {} inside; self_contact {stage_ms:?} ms, {:.3} ms a step (median); {}",
            counted.len(),
            s.self_intersections,
            s.self_contact,
            s.final_strain,
            s.penetrating,
            s.ms_per_iteration.median,
            t.device()
        );
        if !s.stable || counted.len() < 10 || s.self_contact.is_none() {
            failures.push(format!("{scene}: stable {}, {} checked steps, counts {:?}", s.stable, counted.len(), s.self_contact));
        }
        let allowed = if scene == "self-fold" { 0 } else { 20 };
        // self-fold: none at any checked step; the T-shirt: at rest.
        if (scene == "self-fold" && worst > allowed) || s.self_intersections > allowed {
            failures.push(format!("{scene}: at most {worst} crossings, {} at the end (allowed {allowed})", s.self_intersections));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// Issue 46 item 1 on t3, the untangling: the poked-through sheets
/// (tests/common), whose poked vertex the edges through the lower sheet
/// part from its own, are uncrossed within 50 steps on the device (its
/// union-find run by many threads at once), as the reference and the host
/// build of the kernels uncross them (tests/self_contact.rs,
/// tests/cuda_proximity.rs), and stay so.
#[test]
fn t3_proximity_untangles_a_vertex_started_through_another_sheet() {
    if !available() {
        return;
    }
    let (model, s) = poked_through();
    let mut t = t3(&model).unwrap();
    let c = crossings_every_10(&model, t.as_mut(), s, 300);
    eprintln!("t3, poked through: crossings {c:?}; {}", t.device());
    assert!(c[0].1 > 0, "it starts crossed: {c:?}");
    let cleared = c.iter().find(|(_, n)| *n == 0).map(|(s, _)| *s).unwrap_or_else(|| panic!("never untangled: {c:?}"));
    assert!(cleared <= 50, "untangled by step {cleared}: {c:?}");
    assert!(c.iter().filter(|(s, _)| *s >= cleared).all(|(_, n)| *n == 0), "and stays so: {c:?}");
}

/// Graph batches of quiet steps give bit for bit the steps launched one at
/// a time (the BVH refit, rays and response inside the graphs).
#[test]
fn t3_graph_batches_give_the_same_steps_as_single_launches() {
    if !available() {
        return;
    }
    for scene in ["drop-sphere", "self-fold"] {
        let model = Model::build(&load(scene)).unwrap();
        let body = Some(Arc::new(model.body.at(0.0)));
        let quiet = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: false };
        let mut batched = t3(&model).unwrap();
        let mut s = model.initial_state();
        clothbench::technique::advance_from(batched.as_mut(), &model, &mut s, 300, &quiet).unwrap();
        assert!(batched.device().contains("as CUDA graphs"), "{}", batched.device());
        let mut single = t3(&model).unwrap();
        let mut r = model.initial_state();
        single.upload(&model, &r).unwrap();
        for _ in 0..300 {
            single.step(&model, &quiet).unwrap();
        }
        single.download(&model, &mut r, &mut Default::default()).unwrap();
        assert!(s.x == r.x && s.v == r.v, "{scene}: graph batches and single launches differ");
    }
}

/// The CLI runs t3 with the BVH stages and ray tracing as their own stages.
#[test]
fn t3_runs_from_the_command_line_with_bvh_stages() {
    if !available() {
        return;
    }
    let bin = std::env::var("CLOTHBENCH_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_clothbench").to_string());
    let out = std::process::Command::new(bin).args(["run", "self-fold", "--technique", "t3", "--steps", "200", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["technique"], "t3");
    assert_eq!(v["stable"], true);
    let stages: Vec<&str> = v["stage_ms"].as_array().unwrap().iter().map(|p| p[0].as_str().unwrap()).collect();
    for s in ["cloth_bvh", "normals", "collision", "response"] {
        assert!(stages.contains(&s), "no {s} in {stages:?}");
    }
    // The plane's BVH is built once, before the first step: planned, not timed per step.
    let planned = v["stages"].to_string();
    assert!(planned.contains("body_bvh (built once)"), "{planned}");
    eprintln!("t3 self-fold stage_ms: {}", v["stage_ms"]);
}

/// t3 and each of its ablations reports, records and replays under its
/// own registry name (an ablation never as t3).
#[test]
fn every_t3_entry_reports_records_and_replays_under_its_own_name() {
    for spec in clothbench::registry::TECHNIQUES.iter().filter(|t| t.name == "t3" || t.ablation_of == Some("t3")) {
        assert_identity_round_trip(spec.name, "hang");
    }
}
