//! Jacobi velocity modification on the reference (issue 45, item 1: a
//! formulation whose passes could stay on chip): every vertex the mean of
//! its springs' corrections from the pass's start. Measured against the
//! paper's Gauss–Seidel (docs/results/dev-machine/velocity-modification-jacobi.md).
mod common;
use clothbench::model::plan::StepOp;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use common::*;
use glam::DVec3;

fn jacobi(scene: &str, passes: u32) -> clothbench::scene::LoadedScene {
    let mut s = load(scene);
    s.scene.simulation.velocity_modification = clothbench::scene::VelocityModification::Jacobi;
    s.scene.simulation.velocity_passes = passes;
    s
}

#[test]
fn a_jacobi_step_plans_one_op_a_pass() {
    let model = Model::build(&jacobi("hang", 5)).unwrap();
    let plan = model.step_plan(CollisionMethod::Exact);
    let passes: Vec<u32> = plan.ops.iter().filter_map(|op| if let StepOp::LimitJacobi { pass } = op { Some(*pass) } else { None }).collect();
    assert_eq!(passes, [0, 1, 2, 3, 4]);
    assert!(!plan.ops.iter().any(|op| matches!(op, StepOp::LimitClass { .. })), "{:?}", plan.ops);
}

/// No spring of a pass sees another's correction: the pass is the same in
/// any spring order (Gauss–Seidel's is not), up to the rounding of the sums.
#[test]
fn a_jacobi_pass_is_the_same_in_any_spring_order() {
    let model = Model::build(&jacobi("hang", 1)).unwrap();
    let mut r = Lcg(45);
    let s = model.initial_state();
    // Springs stretched past their limit all over: the end-of-step
    // positions a few millimetres off the rest ones, velocities of 1 m/s.
    let x: Vec<DVec3> = s.x.iter().map(|p| *p + DVec3::new(r.next(), r.next(), r.next()) * 0.006).collect();
    let v: Vec<DVec3> = s.v.iter().map(|_| DVec3::new(r.next(), r.next(), r.next())).collect();
    let pass = |m: &Model| {
        let (mut x, mut v) = (x.clone(), v.clone());
        assert!(clothbench::cpu::velocity_modification_jacobi(m, &mut x, &mut v));
        (x, v)
    };
    let (x0, v0) = pass(&model);
    let mut shuffled = model.clone();
    let tethers = shuffled.limit_colour_offsets[1] as usize;
    let springs = &mut shuffled.limited_springs[tethers..];
    for k in (1..springs.len()).rev() {
        springs.swap(k, ((r.next() * 0.5 + 0.5) * k as f64) as usize);
    }
    let (x1, v1) = pass(&shuffled);
    let worst = v0.iter().zip(&v1).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
    assert!(worst < 1e-12 && x0.iter().zip(&x1).all(|(a, b)| (*a - *b).length() < 1e-12), "order changed the pass by {worst} m/s");
    assert!(v0.iter().zip(&v).any(|(a, b)| (*a - *b).length() > 1e-3), "the pass corrected something");
}

/// On the hanging sheet, Jacobi passes limit the strain as Gauss–Seidel's
/// do, needing more of them: 32 hold the whole run within τ + 1.5% and end
/// within τ + 0.1%; 4 leave it further out than 4 Gauss–Seidel passes do.
#[test]
fn jacobi_passes_hold_the_hanging_sheet_within_tau_given_enough_of_them() {
    let run = |scene: clothbench::scene::LoadedScene| run_scene(&scene, CollisionMethod::Exact, 2000).1.summary;
    let tau = load("hang").scene.simulation.tau;
    let many = run(jacobi("hang", 32));
    assert!(many.stable && many.max_strain <= tau + 0.015 && many.final_strain <= tau + 0.001, "max {} final {}", many.max_strain, many.final_strain);
    let few = run(jacobi("hang", 4));
    let mut gs = load("hang");
    gs.scene.simulation.velocity_passes = 4;
    let gs = run(gs);
    assert!(few.max_strain > gs.max_strain, "4 Jacobi passes {} against 4 Gauss–Seidel {}", few.max_strain, gs.max_strain);
}

/// The regression moving-body exposed (docs/results/dev-machine/velocity-modification-jacobi.md,
/// 2026-12-25): a sphere lifts a cloth pinned at its four corners, every
/// spring in tension at once, and plain Jacobi passes, a vertex taking the
/// mean of opposed corrections, end the run at strain 0.25 with 24 passes;
/// the same passes with Chebyshev's acceleration end it within τ + 1 %, as
/// Gauss–Seidel's do.
#[test]
fn chebyshev_jacobi_holds_the_cloth_the_rising_sphere_stretches_where_plain_jacobi_does_not() {
    let with = |vm| {
        let mut s = load("moving-body");
        s.scene.simulation.velocity_modification = vm;
        s.scene.simulation.velocity_passes = 24;
        s
    };
    use clothbench::scene::VelocityModification::{Jacobi, JacobiChebyshev};
    let tau = load("moving-body").scene.simulation.tau;
    let (plain, accelerated) = std::thread::scope(|t| {
        let plain = t.spawn(|| run_scene(&with(Jacobi), CollisionMethod::Image, 1500).1.summary);
        let accelerated = t.spawn(|| run_scene(&with(JacobiChebyshev), CollisionMethod::Image, 1500).1.summary);
        (plain.join().unwrap(), accelerated.join().unwrap())
    });
    eprintln!("moving-body, 24 passes: final strain {:.4} plain, {:.4} accelerated", plain.final_strain, accelerated.final_strain);
    assert!(accelerated.stable && accelerated.final_strain <= tau + 0.01, "accelerated: final strain {}", accelerated.final_strain);
    assert!(plain.final_strain > tau + 0.05, "plain Jacobi now holds moving-body ({}): the test no longer sees the regression", plain.final_strain);
}

/// A GPU technique refuses the accelerated passes by name, before it looks
/// for a device (so CI sees the refusal), and the cpu reference takes them.
#[test]
fn only_the_reference_runs_chebyshev_jacobi_passes() {
    let mut s = load("hang");
    s.scene.simulation.velocity_modification = clothbench::scene::VelocityModification::JacobiChebyshev;
    let model = Model::build(&s).unwrap();
    for name in ["t1", "t2", "t2-tile", "t3"] {
        let method = if name == "t3" { CollisionMethod::Rays } else { CollisionMethod::Image };
        let e = clothbench::make_technique(name, &model, method).err().unwrap_or_else(|| panic!("{name} took jacobi_chebyshev"));
        assert!(e.to_string().contains("jacobi_chebyshev\" runs on the cpu reference only"), "{name}: {e}");
    }
    assert!(clothbench::make_technique("cpu", &model, CollisionMethod::Exact).is_ok());
}

/// The bench's bandwidth floor counts a Jacobi pass as its kernel moves
/// it: x and v once and every class's link, not a sweep a class (measured
/// on an H200, the Gauss–Seidel count put t2's Jacobi step at 0.4x its
/// kernels' floor).
#[test]
fn the_traffic_model_counts_a_jacobi_pass_once_a_vertex() {
    let bytes = |vm, passes| {
        let mut s = load("drop-sphere");
        s.scene.simulation.velocity_modification = vm;
        s.scene.simulation.velocity_passes = passes;
        clothbench::wgpu_image::bytes_per_vertex_step(&Model::build(&s).unwrap(), clothbench::wgpu_image::Fusion::None)
    };
    use clothbench::scene::VelocityModification::{GaussSeidel, Jacobi};
    let (none, gs, jacobi) = (bytes(GaussSeidel, 0), bytes(GaussSeidel, 8), bytes(Jacobi, 8));
    assert_eq!(bytes(Jacobi, 0), none);
    assert!(jacobi > none && jacobi < gs / 2.0, "no passes {none} B, 8 Gauss-Seidel {gs} B, 8 Jacobi {jacobi} B");
}
