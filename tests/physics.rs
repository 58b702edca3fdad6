//! Tests that fail when the cloth model is wrong.
mod common;
use clothbench::cpu::CpuTechnique;
use clothbench::model::Model;
use clothbench::scene::{CollisionMethod, Integrator};
use common::*;
use glam::DVec3;

fn free_cloth(gravity: bool, damping: f64, passes: u32) -> String {
    format!(
        r#"description = "free cloth"
[simulation]
dt = 0.0005
steps = 100
gravity = [0.0, {}, 0.0]
velocity_passes = {passes}
[[cloth]]
grid = [8, 8]
spacing = 0.02
mass = 0.05
stretch = 40.0
shear = 15.0
bend = 2.0
damping = {damping}
"#,
        if gravity { -9.81 } else { 0.0 }
    )
}

fn perturbed(model: &Model, seed: u64, dx: f64, dv: f64) -> clothbench::model::State {
    let mut s = model.initial_state();
    let mut r = Lcg(seed);
    for i in 0..s.x.len() {
        s.x[i] += DVec3::new(r.next(), r.next(), r.next()) * dx;
        s.v[i] = DVec3::new(r.next(), r.next(), r.next()) * dv;
    }
    s
}

fn momentum(model: &Model, s: &clothbench::model::State) -> DVec3 {
    s.v.iter().zip(&model.mass).map(|(v, m)| *v * *m).sum()
}

#[test]
fn pinned_vertices_never_move() {
    let scene = load("hang");
    let model = Model::build(&scene).unwrap();
    let pinned: Vec<usize> = (0..model.vertex_count()).filter(|&i| model.is_pinned(i)).collect();
    assert_eq!(pinned.len(), 2);
    let mut tech = CpuTechnique::new(&model, CollisionMethod::Exact);
    let start = model.initial_state();
    let mut moved_any = false;
    steps_from(&model, &mut tech, start.clone(), 400, |s| {
        for &p in &pinned {
            assert_eq!(s.x[p], start.x[p], "pinned vertex {p} moved");
        }
        moved_any |= s.x[model.vertex_count() - 1] != start.x[model.vertex_count() - 1];
    });
    assert!(moved_any, "the free corner should fall");
}

#[test]
fn momentum_is_conserved_without_gravity_and_damping() {
    // Velocity modification is on too: it must keep momentum.
    let scene = from_text(&free_cloth(false, 0.0, 4));
    let model = Model::build(&scene).unwrap();
    let mut tech = CpuTechnique::new(&model, CollisionMethod::Exact);
    let s0 = perturbed(&model, 7, 0.004, 0.3);
    let p0 = momentum(&model, &s0);
    let mut worst: f64 = 0.0;
    let end = steps_from(&model, &mut tech, s0.clone(), 300, |s| worst = worst.max((momentum(&model, s) - p0).length()));
    assert!(worst < 1e-12, "momentum drifted by {worst:e} kg m/s");
    assert!(end.x != s0.x, "the cloth should move");
}

#[test]
fn energy_falls_with_damping_and_no_driving() {
    let scene = from_text(&free_cloth(false, 0.002, 0));
    let model = Model::build(&scene).unwrap();
    let mut tech = CpuTechnique::new(&model, CollisionMethod::Exact);
    let s0 = perturbed(&model, 3, 0.004, 0.0);
    let e = |s: &clothbench::model::State| {
        let (k, p) = model.energy(s);
        k + p
    };
    let e0 = e(&s0);
    let mut samples = vec![e0];
    let mut n = 0;
    steps_from(&model, &mut tech, s0, 2000, |s| {
        n += 1;
        if n % 200 == 0 {
            samples.push(e(s));
        }
    });
    for w in samples.windows(2) {
        assert!(w[1] < w[0] * 1.001 + 1e-12, "energy rose: {samples:?}");
    }
    assert!(*samples.last().unwrap() < 0.5 * e0, "damping should remove most energy: {samples:?}");
}

#[test]
fn velocity_modification_keeps_hang_strain_near_tau() {
    let mut scene = load("hang");
    scene.scene.simulation.velocity_passes = 16;
    let (model, with) = run_scene(&scene, CollisionMethod::Exact, 1500);
    let tau = model.sim.tau;
    assert!(with.summary.stable);
    assert!(with.summary.max_strain <= tau + 0.03, "strain {} with velocity modification, tau {tau}", with.summary.max_strain);

    scene.scene.simulation.velocity_passes = 0;
    let (_, without) = run_scene(&scene, CollisionMethod::Exact, 1500);
    assert!(without.summary.max_strain > 3.0 * tau, "strain {} without velocity modification should over-stretch", without.summary.max_strain);
}

#[test]
fn cloth_dropped_on_sphere_ends_without_penetration_under_exact() {
    let scene = load("drop-sphere");
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 1200);
    let s = &out.summary;
    assert!(s.stable);
    assert!(s.reported_collisions > 0, "the cloth should touch the sphere");
    assert_eq!(s.penetrating, 0, "penetrating vertices at the end");
    assert_eq!(s.misses, 0);
    assert_eq!(s.false_hits, 0);
    // The cloth rests on the sphere (top at y = 0.2), not below it.
    let centre = out.state.x[16 * 32 + 16];
    assert!(centre.y > 0.19 && centre.y < 0.23, "centre vertex at {centre}");
}

fn converge_error(dt: f64) -> f64 {
    let mut scene = load("hang");
    scene.scene.simulation.dt = dt;
    let steps = (0.2 / dt).round() as u64;
    scene.scene.simulation.integrator = Integrator::SymplecticEuler;
    let (_, a) = run_scene(&scene, CollisionMethod::Exact, steps);
    scene.scene.simulation.integrator = Integrator::Verlet;
    let (_, b) = run_scene(&scene, CollisionMethod::Exact, steps);
    a.state.x.iter().zip(&b.state.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max)
}

#[test]
fn integrators_converge_towards_each_other_as_dt_shrinks() {
    let e1 = converge_error(1e-3);
    let e2 = converge_error(2.5e-4);
    assert!(e1 > 0.0, "the two integrators should differ at finite dt");
    assert!(e2 < 0.5 * e1, "difference {e2:e} at dt/4 should be well under {e1:e} at dt");
}

#[test]
fn skirt_seams_close_and_hold() {
    let scene = load("skirt");
    let (model, out) = run_scene(&scene, CollisionMethod::Exact, 2500);
    assert!(out.summary.stable);
    // The panels start 0.32 m apart. Rectangular panels cannot close over the
    // hips (wider than the skirt): every pair closes and holds, except those
    // the body itself keeps apart.
    let body = model.body.at(out.state.time);
    let closed = out.state.seam_closed.iter().filter(|c| **c).count();
    assert!(closed >= model.seams.len() / 2, "only {closed} of {} seam pairs closed", model.seams.len());
    for (p, c) in model.seams.iter().zip(&out.state.seam_closed) {
        let (a, b) = (out.state.x[p.a as usize], out.state.x[p.b as usize]);
        if *c {
            assert!((a - b).length() < 1e-9, "closed seam pair {}-{} has a gap of {} m", p.a, p.b, (a - b).length());
        } else {
            let mid = body.query((a + b) * 0.5).unwrap();
            assert!(mid.distance < model.collision.offset, "open seam pair {}-{} is not held apart by the body (gap {} m)", p.a, p.b, (a - b).length());
        }
    }
    assert_eq!(out.summary.penetrating, 0);
}

#[test]
fn stiff_scene_far_beyond_the_bound_is_caught_and_stopped() {
    let mut scene = load("stiff");
    let model = Model::build(&scene).unwrap();
    scene.scene.simulation.dt = model.stability_bound() * 3.0;
    // Velocity modification limits stretch, and with it hides the instability.
    scene.scene.simulation.velocity_passes = 0;
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 2000);
    let b = out.blowup.expect("a blow-up should be detected");
    assert!(!out.summary.stable);
    assert!(b.step >= 1 && out.state.step == b.step - 1, "state kept up to the step before the blow-up");
    assert!(out.state.x.iter().all(|p| p.is_finite()));
    let msg = b.to_string();
    assert!(msg.contains("step") && msg.contains("vertex") && msg.contains("stability bound"), "{msg}");
}

#[test]
fn stiff_scene_is_stable_well_under_the_bound() {
    let mut scene = load("stiff");
    let model = Model::build(&scene).unwrap();
    scene.scene.simulation.dt = model.stability_bound() * 0.25;
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, 1000);
    assert!(out.summary.stable, "{:?}", out.summary.blowup);
}

/// A pinned 12x12 grid, no contact, no velocity modification, with
/// `damping` N·s/m: its positions after 0.1 s at `dt` with `integrator`.
fn order_grid_positions(integrator: &str, damping: f64, dt: f64) -> Vec<DVec3> {
    let steps = (0.1 / dt).round() as u64;
    let scene = from_text(&format!(
        r#"description = "order of accuracy"
[simulation]
dt = {dt}
steps = {steps}
integrator = "{integrator}"
velocity_passes = 0
[[cloth]]
grid = [12, 12]
spacing = 0.02
origin = [0.0, 1.0, 0.0]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, 1.0]
mass = 0.1
stretch = 40.0
shear = 15.0
bend = 2.0
damping = {damping}
pins = [[0, 0], [11, 0]]
"#
    ));
    let (_, out) = run_scene(&scene, CollisionMethod::Exact, steps);
    out.state.x
}

/// Error ratios per halving of dt from `dt0` (three runs), against dt = 1.25e-6 s.
fn error_ratios(integrator: &str, damping: f64, dt0: f64) -> Vec<f64> {
    let reference = order_grid_positions(integrator, damping, 1.25e-6);
    let err = |dt: f64| order_grid_positions(integrator, damping, dt).iter().zip(&reference).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
    let e: Vec<f64> = [dt0, dt0 / 2.0, dt0 / 4.0].into_iter().map(err).collect();
    eprintln!("{integrator}, damping {damping}: max position errors {e:?}");
    e.windows(2).map(|w| w[0] / w[1]).collect()
}

/// Leapfrog is second order with the damping the scenes use too (the
/// viscous force half at the new velocity): halving dt divides its error by
/// about 4; the two Euler methods are first order (about 2). Guards the
/// damped leapfrog that used to be first order (ratio 2.0).
#[test]
fn leapfrog_stays_second_order_with_damping_and_the_euler_methods_are_first_order() {
    for damping in [0.0, 0.01] {
        let r = error_ratios("verlet", damping, 1e-4);
        assert!(r.iter().all(|&q| q >= 3.5), "verlet with damping {damping}: error ratios per halving {r:?}, expected >= 3.5");
    }
    // Forward Euler grows the stiff modes above dt = gamma/omega^2 (about 3e-5 s here): smaller steps.
    for (integrator, dt0) in [("symplectic_euler", 1e-4), ("forward_euler", 2.5e-5)] {
        let r = error_ratios(integrator, 0.01, dt0);
        assert!(r.iter().all(|&q| (1.6..2.6).contains(&q)), "{integrator}: error ratios per halving {r:?}, expected about 2");
    }
}

/// Velocity modification stops early only at a fixed point: a pass that
/// changed no velocity but whose seam rejoin moved a seam's ends (the
/// response moves each end on its own) is not one, since the rejoined
/// point can stretch a spring past its limit. Two strips sewn edge to edge,
/// their sewn columns 3.8 cm apart with every spring within τ: the rejoin
/// after the first pass stretches the left strip's last springs to twice
/// their length, and the passes after it must run, as they do on the GPUs
/// (which always run every pass). Stopping there left them at 105%.
#[test]
fn velocity_modification_runs_on_after_a_rejoin_that_moved_a_seam() {
    let (l, r) = (grid_strip("left", [5, 9], 0.02, [-0.08, 0.0, 0.0]), grid_strip("right", [5, 9], 0.02, [0.0, 0.0, 0.0]));
    let seam = "[[seam]]\na = { cloth = \"left\", edge = \"i_max\" }\nb = { cloth = \"right\", edge = \"i0\" }\n";
    let text = format!("description = \"two strips sewn\"\n[simulation]\ndt = 0.001\nsteps = 1\ngravity = [0.0, 0.0, 0.0]\nvelocity_passes = 8\n{l}{r}{seam}");
    let model = Model::build(&from_text(&text)).unwrap();
    let mut s = model.initial_state();
    s.seam_closed.iter_mut().for_each(|c| *c = true);
    // The left strip's sewn column 1.9 mm to the right (its springs at 9.5%),
    // the right strip's 4 cm (past its neighbour column: every spring of it at rest).
    for p in &model.seams {
        s.x[p.a as usize].x += 0.0019;
        s.x[p.b as usize].x += 0.04;
    }
    let strain = |x: &[DVec3]| model.limited_springs.iter().map(|&(i, j, rest)| (x[i as usize] - x[j as usize]).length() / rest - 1.0).fold(0.0, f64::max);
    assert!(strain(&s.x) < model.sim.tau, "the set-up has a spring past its limit: {}", strain(&s.x));
    let (mut x, mut v) = (s.x.clone(), s.v.clone());
    let passes = clothbench::cpu::modify_velocities(&model, &mut x, &mut v, Some(&s.seam_closed), model.sim.velocity_passes);
    eprintln!("{passes} passes, strain {:.3} after", strain(&x));
    assert!(passes > 1, "stopped after the first pass, its rejoin having moved the seam (strain {:.3} left)", strain(&x));
    assert!(strain(&x) < 0.6, "strain {:.3} after {passes} passes", strain(&x));
}
