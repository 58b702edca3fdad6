//! Technique 1 (wgpu) against the CPU reference with the same (image)
//! collision method. Runs wherever wgpu finds an adapter (lavapipe in CI);
//! without one each test says SKIPPED and returns.
mod common;
use clothbench::collision::image::{camera_box, DepthNormalMaps};
use clothbench::collision::Contacts;
use clothbench::gpu::GpuContext;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use clothbench::technique::{advance_from, step_from, Control, Technique};
use clothbench::wgpu_image::WgpuTechnique;
use common::lockstep::*;
use common::*;
use std::sync::Arc;

/// The process's shared device, as every technique the CLI makes uses.
fn gpu() -> Option<Arc<GpuContext>> {
    match GpuContext::shared() {
        Ok(g) => Some(g),
        Err(e @ clothbench::gpu::GpuError::NoAdapter { .. }) => {
            skip("no GPU adapter", e);
            None
        }
        // An adapter that is there but gives no device is a failure, not a skip.
        Err(e) => panic!("{e}"),
    }
}

struct Trajectory {
    /// Largest distance between the two runs at any compared step, m.
    max_distance: f64,
    /// Largest distance before either run reports a contact: f32 rounding
    /// only, m. From the first contact on, a vertex on an f32 rounding edge
    /// (a pixel border, its depth against a surface's) can be pushed by one
    /// run and not the other, or to another pixel's surface, and the runs
    /// part by up to such a push, passed on through the springs;
    /// `lockstep` checks each step's contacts on their own.
    max_before_contact: f64,
    first_contact: Option<u64>,
    cpu_reported: usize,
    gpu_reported: usize,
    cpu_wrong: usize,
    gpu_wrong: usize,
}

/// Steps cpu (image) and t1 side by side from the same initial state, the
/// cpu reference colliding with the maps t1 drew: rasterisers differ at the
/// sub-pixel level (NVIDIA's and lavapipe's do), and a vertex near a
/// silhouette then meets a different surface. The maps themselves are
/// compared in `t1_maps_match_the_cpu_maps_up_to_edge_pixels`.
fn side_by_side(gpu: &Arc<GpuContext>, scene: &str, steps: u64) -> (Model, Trajectory) {
    side_by_side_on(gpu, &load(scene), steps)
}

fn side_by_side_on(gpu: &Arc<GpuContext>, loaded: &clothbench::scene::LoadedScene, steps: u64) -> (Model, Trajectory) {
    let model = Model::build(loaded).unwrap();
    let mut cpu = clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Image);
    let mut t1 = WgpuTechnique::new(gpu.clone(), &model, CollisionMethod::Image).unwrap();
    let (mut a, mut b) = (model.initial_state(), model.initial_state());
    let (mut na, mut nb) = (a.clone(), b.clone());
    let (mut ca, mut cb) = (Contacts::default(), Contacts::default());
    let mut tr = Trajectory { max_distance: 0.0, max_before_contact: 0.0, first_contact: None, cpu_reported: 0, gpu_reported: 0, cpu_wrong: 0, gpu_wrong: 0 };
    let moving = !model.body.is_static();
    for k in 0..steps {
        let t = (k + 1) as f64 * model.sim.dt;
        let body = model.body.is_present().then(|| Arc::new(model.body.at(if moving { t } else { 0.0 })));
        // A moving body's velocity over the step: both draw it into their velocity maps.
        let velocity = body
            .as_ref()
            .filter(|_| moving)
            .map(|end| clothbench::technique::body_velocity_over(&model, &model.body.at(t - model.sim.dt), end, t - model.sim.dt));
        let control = Control { body: body.clone().map(Into::into), body_moved: moving, body_velocity: velocity, record_rays: false, readback: true };
        step_from(&mut t1, &model, &b, &mut nb, &control, &mut cb).unwrap();
        if let Some(maps) = &cb.maps {
            cpu.use_maps(maps.clone());
        }
        step_from(&mut cpu, &model, &a, &mut na, &control, &mut ca).unwrap();
        std::mem::swap(&mut a, &mut na);
        std::mem::swap(&mut b, &mut nb);
        let d = a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
        tr.max_distance = tr.max_distance.max(d);
        if ca.reported_count() + cb.reported_count() > 0 {
            tr.first_contact.get_or_insert(k + 1);
        }
        if tr.first_contact.is_none() {
            tr.max_before_contact = tr.max_before_contact.max(d);
        }
        if let Some(body) = &body {
            tr.cpu_reported += ca.reported_count();
            tr.gpu_reported += cb.reported_count();
            let ta = clothbench::metrics::detection_truth(&model, body, &ca.positions, &ca.body, &a.x, &a.v);
            let tb = clothbench::metrics::detection_truth(&model, body, &cb.positions, &cb.body, &b.x, &b.v);
            tr.cpu_wrong += ta.misses.len() + ta.false_hits.len();
            tr.gpu_wrong += tb.misses.len() + tb.false_hits.len();
        }
    }
    (model, tr)
}

impl Trajectory {
    /// What a failed assertion should say.
    fn describe(&self, steps: u64) -> String {
        format!(
            "over {steps} steps: max distance {:.3e} m, {:.3e} m before the first contact ({}); reported cpu {} / t1 {}",
            self.max_distance,
            self.max_before_contact,
            self.first_contact.map_or("none".into(), |k| format!("step {k}")),
            self.cpu_reported,
            self.gpu_reported
        )
    }

    /// The agreement asserted on scenes with a body: f32 rounding
    /// (`rounding`, m) until the first contact, and no more than `parted`
    /// (m) after it.
    fn assert_agrees(&self, scene: &str, steps: u64, rounding: f64, parted: f64) {
        // Printed when passing too: gpu-run.sh logs the figures a GPU gives (--nocapture).
        eprintln!("trajectory {scene}: {}", self.describe(steps));
        assert!(self.cpu_reported > 0 && self.gpu_reported > 0, "no contacts: {}", self.describe(steps));
        assert!(self.max_before_contact < rounding, "t1 and cpu part before any contact: {}", self.describe(steps));
        assert!(self.max_distance < parted, "t1 and cpu part too far: {}", self.describe(steps));
    }
}

fn lockstep(gpu: &Arc<GpuContext>, scene: &str, steps: u64) -> Lockstep {
    lockstep_of(scene, steps, |model| Box::new(WgpuTechnique::new(gpu.clone(), model, CollisionMethod::Image).unwrap()))
}

#[test]
fn t1_takes_each_step_as_the_cpu_reference_does() {
    let Some(g) = gpu() else { return };
    // Contacts from step 188 (drop-sphere), 60 (occlusion), 414 (moving-body), 28 (skirt).
    for (scene, steps) in [("drop-sphere", 300), ("occlusion", 400), ("moving-body", 500), ("skirt", 200)] {
        lockstep(&g, scene, steps).assert_agrees(scene, 0.02, 1e-2);
    }
}

#[test]
fn t1_follows_the_cpu_reference_in_hang() {
    let Some(g) = gpu() else { return };
    let (_, tr) = side_by_side(&g, "hang", 400);
    eprintln!("trajectory hang: {}", tr.describe(400));
    assert!(tr.max_distance < 2e-4, "t1 and cpu differ by {} m over 400 steps", tr.max_distance);
}

/// Jacobi velocity modification (issue 45) in t1's shaders: on hang with
/// its springs softened so the passes act, t1 follows the cpu reference's
/// Jacobi passes over 300 steps, far closer than the reference's own
/// Gauss–Seidel passes come to them (so a t1 still sweeping classes fails).
#[test]
fn t1_runs_jacobi_passes_as_the_cpu_reference_does() {
    let Some(g) = gpu() else { return };
    let soft = |vm| {
        let mut scene = load("hang");
        scene.scene.simulation.velocity_modification = vm;
        scene.scene.simulation.velocity_passes = 6;
        scene.scene.cloths.iter_mut().for_each(|c| c.stretch *= 0.05);
        Model::build(&scene).unwrap()
    };
    let quiet = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: false };
    let run = |t: &mut dyn Technique, model: &Model| {
        let mut s = model.initial_state();
        advance_from(t, model, &mut s, 300, &quiet).unwrap();
        s
    };
    let (jacobi, gauss_seidel) = (soft(clothbench::scene::VelocityModification::Jacobi), soft(clothbench::scene::VelocityModification::GaussSeidel));
    let reference = run(&mut clothbench::cpu::CpuTechnique::new(&jacobi, CollisionMethod::Image), &jacobi);
    let other = run(&mut clothbench::cpu::CpuTechnique::new(&gauss_seidel, CollisionMethod::Image), &gauss_seidel);
    let worst = |a: &clothbench::model::State, b: &clothbench::model::State| a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    let t1 = run(&mut WgpuTechnique::new(g.clone(), &jacobi, CollisionMethod::Image).unwrap(), &jacobi);
    let (d, apart) = (worst(&t1, &reference), worst(&other, &reference));
    eprintln!("t1 (jacobi) vs cpu on soft hang after 300 steps: worst {d:.3e} m; the reference's Gauss-Seidel passes end {apart:.3e} m from its Jacobi ones");
    assert!(apart > 1e-3, "the two formulations should differ on soft hang: {apart:e} m");
    assert!(d < 1e-4, "t1: {d:e} m from the reference's Jacobi passes");
}

#[test]
fn t1_follows_the_cpu_reference_with_forward_euler() {
    let Some(g) = gpu() else { return };
    let mut scene = load("hang");
    scene.scene.simulation.integrator = clothbench::scene::Integrator::ForwardEuler;
    scene.scene.simulation.dt = 1e-4;
    let (_, tr) = side_by_side_on(&g, &scene, 200);
    eprintln!("trajectory hang, forward Euler: {}", tr.describe(200));
    assert!(tr.max_distance < 1e-4, "t1 and cpu differ by {} m over 200 forward-Euler steps", tr.max_distance);
}

/// The damped leapfrog's kick takes half the viscous force at the new
/// velocity (theta from model::vertex_update::damping_theta, handed to the shader as bits).
#[test]
fn t1_follows_the_cpu_reference_with_the_damped_leapfrog() {
    let Some(g) = gpu() else { return };
    let mut scene = load("hang");
    scene.scene.simulation.integrator = clothbench::scene::Integrator::Verlet;
    for c in &mut scene.scene.cloths {
        c.damping *= 20.0;
    }
    let (_, tr) = side_by_side_on(&g, &scene, 200);
    eprintln!("trajectory hang, damped leapfrog: {}", tr.describe(200));
    // 2.5e-7 m here on lavapipe; an explicit kick instead (theta = 0) gives 4e-5 m.
    assert!(tr.max_distance < 5e-6, "t1 and cpu differ by {} m over 200 leapfrog steps", tr.max_distance);
}

#[test]
fn t1_looks_along_the_ground_normal_as_the_cpu_reference_does() {
    let Some(g) = gpu() else { return };
    // self-fold's body is a ground plane: the maps look along y.
    let mut scene = load("self-fold");
    scene.scene.collision.method = CollisionMethod::Image;
    scene.scene.collision.self_collision = false;
    let (model, tr) = side_by_side_on(&g, &scene, 400);
    assert_eq!(model.view_axis, 1);
    // The cloth folds onto itself on the ground: a flipped contact decision is passed on further.
    tr.assert_agrees("self-fold (image)", 400, 1e-5, 2e-2);
}

#[test]
fn t1_follows_the_cpu_reference_on_the_sphere() {
    let Some(g) = gpu() else { return };
    // Contacts from step 188. lavapipe: 1.7e-7 m, no differing decision
    // through step 300; an H100: 2.3 mm at step 300 after a decision flipped.
    let (_, tr) = side_by_side(&g, "drop-sphere", 300);
    tr.assert_agrees("drop-sphere", 300, 1e-5, 1e-2);
}

/// A t1 with batched steps fused as `fusion` (the tile shapes through `with_tile`).
fn t1_fused(g: &Arc<GpuContext>, model: &Model, fusion: clothbench::wgpu_image::Fusion) -> WgpuTechnique {
    use clothbench::wgpu_image::Fusion;
    let t = WgpuTechnique::new(g.clone(), model, CollisionMethod::Image).unwrap();
    match fusion {
        Fusion::Tile(shape) => t.with_tile(model, shape).unwrap(),
        f => t.with_fusion(f),
    }
}

/// Tile shapes the device can hold (a region beyond its workgroup memory is unavailable, said so).
fn tile_shapes(g: &Arc<GpuContext>, model: &Model) -> Vec<clothbench::wgpu_image::Fusion> {
    use clothbench::wgpu_image::{tile::TileShape, Fusion};
    let mut out = Vec::new();
    for (tile, per) in [(16, 1), (8, 1), (8, 2)] {
        let shape = TileShape::tiled("t1-tile-test", tile, per);
        match WgpuTechnique::new(g.clone(), model, CollisionMethod::Image).unwrap().with_tile(model, shape) {
            Ok(t) => {
                assert!(t.device().contains("tile-resident: "), "{}", t.device());
                out.push(Fusion::Tile(shape));
            }
            Err(e) => eprintln!("SKIPPED tile {tile}, {per} passes a dispatch: {e}"),
        }
    }
    assert!(!out.is_empty(), "no tile shape fits {}", g.info.name);
    out
}

/// Lockstep: from every state of an unfused run, each fused t1 takes one
/// batched step (a batch of one runs the fused kernels); returns, per
/// fusion, the vertex-steps beyond ROUNDING and the largest one-step
/// differences (m, m/s), printed.
fn fused_lockstep(g: &Arc<GpuContext>, model: &Model, fusions: &[clothbench::wgpu_image::Fusion], steps: u64, control: &Control) -> Vec<(usize, f64, f64)> {
    fused_lockstep_from(g, model, model.initial_state(), fusions, steps, control)
}

fn fused_lockstep_from(
    g: &Arc<GpuContext>,
    model: &Model,
    start: clothbench::model::State,
    fusions: &[clothbench::wgpu_image::Fusion],
    steps: u64,
    control: &Control,
) -> Vec<(usize, f64, f64)> {
    use clothbench::wgpu_image::Fusion;
    let mut unfused = t1_fused(g, model, Fusion::None);
    let mut fused: Vec<Box<dyn Technique>> = fusions.iter().map(|f| Box::new(t1_fused(g, model, *f)) as Box<dyn Technique>).collect();
    let differ = batched_lockstep(model, &start, &mut unfused, &mut fused, steps, control);
    let vertex_steps = (steps as usize - 1) * model.vertex_count();
    for (fusion, d) in fusions.iter().zip(&differ) {
        eprintln!(
            "lockstep {fusion:?} against unfused t1, one step at a time: {} of {vertex_steps} vertex-steps differ by more than {:e} m or {:e} m/s; by up to {:.3e} m, {:.3e} m/s",
            d.0, ROUNDING.0, ROUNDING.1, d.1, d.2
        );
    }
    differ
}

/// Batched steps fuse integration and collision into one kernel (no seams
/// in drop-sphere), or run tile-resident; they must follow the reference as
/// the stepwise path does, and take each step as the one-kernel-per-stage
/// path does, to f32 rounding.
#[test]
fn t1_fused_kernels_follow_the_cpu_reference() {
    use clothbench::wgpu_image::Fusion;
    let Some(g) = gpu() else { return };
    // Springs a tenth as stiff: the cloth stretches past tau on the sphere,
    // so every velocity-modification pass matters (with drop-sphere's own
    // springs, a kernel that skipped the last pass stayed within 1e-4 m).
    let loaded = soft_drop_sphere();
    let model = Model::build(&loaded).unwrap();
    let body = Some(Arc::new(model.body.at(0.0)));
    let control = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let run = |t: &mut dyn Technique| {
        let mut s = model.initial_state();
        advance_from(t, &model, &mut s, 300, &control).unwrap();
        s
    };
    let max = |a: &clothbench::model::State, b: &clothbench::model::State| a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    let mut unfused = t1_fused(&g, &model, Fusion::None);
    let unfused_end = run(&mut unfused);
    // The reference collides with the maps t1 drew (see side_by_side).
    let mut reference = clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Image);
    reference.use_maps(unfused.last_maps().expect("t1 made maps"));
    let cpu = run(&mut reference);
    assert_eq!((unfused_end.step, cpu.step), (300, 300));
    // The cloth must have reached the sphere, or collision was not exercised.
    let centre_drop = model.initial_state().x.iter().zip(&unfused_end.x).map(|(p, q)| (p.y - q.y).abs()).fold(0.0, f64::max);
    assert!(centre_drop > 0.05, "the cloth barely moved ({centre_drop} m)");
    let mut fusions = vec![Fusion::IntegrateCollide];
    fusions.extend(tile_shapes(&g, &model));
    for fusion in &fusions {
        let fused = run(&mut t1_fused(&g, &model, *fusion));
        assert_eq!(fused.step, 300);
        // As in t1_follows_the_cpu_reference_on_the_sphere: apart by at most a
        // push at a rounding edge, passed on.
        assert!(max(&fused, &cpu) < 1e-2, "{fusion:?} t1 and cpu differ by {} m over 300 steps", max(&fused, &cpu));
    }
    let vertex_steps = 299 * model.vertex_count();
    for (fusion, d) in fusions.iter().zip(fused_lockstep(&g, &model, &fusions, 300, &control)) {
        // Only a vertex on an f32 rounding edge of a contact decision may differ.
        assert!(d.0 as f64 <= 0.002 * vertex_steps as f64 && d.1 < 1e-2, "{fusion:?}: {d:?}");
    }
}

/// The tile-resident step without a body, with tethers to pins (hang), with
/// forward Euler, and with no velocity-modification passes (the whole step
/// one dispatch): every step within f32 rounding of the unfused kernels.
/// The cloth starts shaken (random velocities up to 30 m/s): velocity
/// modification then acts on every spring in every pass, so a halo one cell
/// too narrow shows (a resting hang barely engages it).
#[test]
fn t1_tile_step_takes_the_unfused_kernels_step_on_pinned_and_forward_euler_cloths() {
    use clothbench::scene::Integrator;
    let Some(g) = gpu() else { return };
    let control = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let shaken = |model: &Model| {
        let mut s = model.initial_state();
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 60.0 - 30.0
        };
        for (i, v) in s.v.iter_mut().enumerate() {
            if !model.is_pinned(i) {
                *v = glam::DVec3::new(next(), next(), next());
            }
        }
        s
    };
    let hang = load("hang");
    let mut forward = load("hang");
    forward.scene.simulation.integrator = Integrator::ForwardEuler;
    forward.scene.simulation.dt *= 0.25;
    let mut no_passes = load("hang");
    no_passes.scene.simulation.velocity_passes = 0;
    for (what, loaded) in [("hang", hang), ("hang, forward Euler", forward), ("hang, no velocity modification", no_passes)] {
        let model = Model::build(&loaded).unwrap();
        assert!(model.limit_colour_offsets[1] > 0, "hang has tethers");
        let shapes = tile_shapes(&g, &model);
        let differ = fused_lockstep_from(&g, &model, shaken(&model), &shapes, 200, &control);
        for (fusion, d) in shapes.iter().zip(differ) {
            // No contacts: nothing but f32 rounding may part them.
            assert!(d.0 == 0 && d.1 < 1e-5 && d.2 < 1e-3, "{what}, {fusion:?}: {d:?}");
        }
    }
}

/// The whole piece in one workgroup (t1-block): a 64-step batch in one
/// dispatch takes the unfused kernels' 64 steps, to f32 rounding passed on
/// over the batch, on hang (tethers) and the softened drop-sphere (contacts).
#[test]
fn t1_block_runs_a_batch_of_steps_in_one_dispatch_as_the_unfused_kernels_do() {
    use clothbench::wgpu_image::{tile::TileShape, Fusion};
    let Some(g) = gpu() else { return };
    let soft = soft_drop_sphere();
    for (scene, loaded) in [("hang", load("hang")), ("drop-sphere (soft)", soft)] {
        let model = Model::build(&loaded).unwrap();
        let body = model.body.is_present().then(|| Arc::new(model.body.at(0.0)));
        let control = Control { body: body.map(Into::into), body_moved: false, body_velocity: None, record_rays: false, readback: true };
        let shape = TileShape::whole("t1-block-test", 64);
        let block = match WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap().with_tile(&model, shape) {
            Ok(t) => t,
            Err(e) => {
                unavailable_or_panic(&format!("t1-block on {scene}"), e);
                continue;
            }
        };
        assert!(block.device().contains("in one workgroup, 64 steps a dispatch"), "{}", block.device());
        let mut block = block;
        let mut unfused = t1_fused(&g, &model, Fusion::None);
        // 300 steps: the first alone, then batches of 64 (4 whole ones) and the rest.
        let (mut a, mut b) = (model.initial_state(), model.initial_state());
        advance_from(&mut block, &model, &mut a, 300, &control).unwrap();
        advance_from(&mut unfused, &model, &mut b, 300, &control).unwrap();
        let worst = a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
        let moved = model.initial_state().x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
        eprintln!("t1-block vs unfused t1 on {scene} after 300 steps: worst {worst:.3e} m (the cloth moved up to {moved:.3} m)");
        assert!(moved > 0.01, "{scene}: the cloth barely moved");
        assert!(worst < 1e-4, "{scene}: t1-block and unfused t1 differ by {worst:e} m");
    }
}

/// On an adapter without timestamp queries a readback step runs the fused
/// kernels too: the tile step then leaves the positions detection saw and
/// the reported flags as the per-stage kernels do.
#[test]
fn t1_tile_readback_steps_without_timestamps_hand_out_what_detection_saw() {
    use clothbench::wgpu_image::{tile::TileShape, Fusion};
    let Some(g) = gpu() else { return };
    let untimed = Arc::new(GpuContext { timestamps: false, ..(*g).clone() });
    let loaded = soft_drop_sphere();
    let model = Model::build(&loaded).unwrap();
    let control = Control { body: Some(model.body.at(0.0).into()), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let mut tiled = WgpuTechnique::new(untimed, &model, CollisionMethod::Image).unwrap().with_tile(&model, TileShape::tiled("t1-tile-test", 16, 1)).unwrap();
    let mut unfused = t1_fused(&g, &model, Fusion::None);
    // Onto the sphere first.
    let mut s = model.initial_state();
    advance_from(&mut unfused, &model, &mut s, 300, &control).unwrap();
    let (mut reported, mut worst, mut flipped) = (0usize, 0.0f64, 0usize);
    for _ in 0..20 {
        let (mut a, mut b) = (s.clone(), s.clone());
        let (mut ca, mut cb) = (clothbench::collision::Contacts::default(), clothbench::collision::Contacts::default());
        step_from(&mut unfused, &model, &s, &mut a, &control, &mut ca).unwrap();
        step_from(&mut tiled, &model, &s, &mut b, &control, &mut cb).unwrap();
        assert_eq!(ca.positions.len(), cb.positions.len());
        for i in 0..model.vertex_count() {
            worst = worst.max((ca.positions[i] - cb.positions[i]).length());
            // Only a vertex on an f32 rounding edge of the decision may go the other way.
            flipped += (ca.body[i].is_some() != cb.body[i].is_some()) as usize;
        }
        reported += cb.body.iter().filter(|c| c.is_some()).count();
        s = a;
    }
    eprintln!("t1-tile readback steps without timestamps: {reported} contacts ({flipped} decided otherwise), detected positions within {worst:.2e} m of the per-stage kernels'");
    assert!(reported > 100 && worst < 1e-5 && flipped * 200 <= reported, "{reported} contacts, {flipped} flipped, {worst:e} m");
}

/// A scene the tile step cannot take (seams) runs t1's kernels and says why.
#[test]
fn t1_tile_says_why_a_seamed_scene_keeps_the_per_stage_kernels() {
    use clothbench::wgpu_image::{tile::TileShape, Fusion};
    let Some(g) = gpu() else { return };
    let model = Model::build(&load("skirt")).unwrap();
    let shape = TileShape::tiled("t1-tile-test", 16, 1);
    let t = t1_fused(&g, &model, Fusion::Tile(shape));
    assert!(t.device().contains("tile-resident step not used:") && t.device().contains("pieces"), "{}", t.device());
}

/// The device-state contract: after `upload` of an earlier state (here one
/// of its own run), t1 goes on from that state, not from its device copy.
#[test]
fn t1_goes_on_from_the_state_uploaded_last() {
    let Some(g) = gpu() else { return };
    let model = Model::build(&load("drop-sphere")).unwrap();
    let control = Control { body: Some(model.body.at(0.0).into()), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let mut s = model.initial_state();
    advance_from(&mut t1, &model, &mut s, 100, &control).unwrap();
    let at_100 = s.clone();
    advance_from(&mut t1, &model, &mut s, 100, &control).unwrap();
    // Back to step 100 while the GPU holds step 200: the same 100 steps again.
    let mut again = at_100.clone();
    advance_from(&mut t1, &model, &mut again, 100, &control).unwrap();
    assert_eq!(again.step, 200);
    let d = s.x.iter().zip(&again.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    let fallen = at_100.x.iter().zip(&s.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    assert!(fallen > 1e-2, "the cloth should move between steps 100 and 200 ({fallen} m)");
    assert!(d < 1e-6, "from the same state the same kernels must give the same steps: {d} m apart");
}

#[test]
fn t1_follows_the_cpu_reference_on_the_seamed_skirt() {
    let Some(g) = gpu() else { return };
    // Contacts from step 28, seams closing from step 50; around step 110
    // (on lavapipe) the first in/out decision on an f32 rounding edge flips
    // and the runs part (7.5 mm by step 200).
    let (model, tr) = side_by_side(&g, "skirt", 100);
    assert!(!model.seams.is_empty());
    tr.assert_agrees("skirt", 100, 1e-5, 1e-2);
}

#[test]
fn t1_follows_the_cpu_reference_with_a_moving_body() {
    let Some(g) = gpu() else { return };
    let (_, tr) = side_by_side(&g, "moving-body", 600);
    tr.assert_agrees("moving-body", 600, 1e-5, 1e-2);
}

#[test]
fn t1_shows_the_same_occlusion_misjudgements_as_the_cpu_image_method() {
    let Some(g) = gpu() else { return };
    // Until the first vertex whose in/out decision sits on an f32 rounding
    // edge flips (around step 180 here), the two runs agree closely and
    // misjudge exactly the same vertices.
    let (_, tr) = side_by_side(&g, "occlusion", 160);
    assert!(tr.max_distance < 1e-4, "t1 and cpu differ by {} m over 160 steps", tr.max_distance);
    assert!(tr.cpu_wrong > 0, "the image method should misjudge the gap");
    assert_eq!(tr.cpu_wrong, tr.gpu_wrong, "misses + false hits");
    // Later the image method's jumps to the wrong surface make the runs part
    // ways, but they keep showing the same kind and amount of misjudgement.
    let (_, tr) = side_by_side(&g, "occlusion", 400);
    let ratio = tr.gpu_wrong as f64 / tr.cpu_wrong as f64;
    assert!((0.8..1.25).contains(&ratio), "cpu {} vs t1 {} misses + false hits", tr.cpu_wrong, tr.gpu_wrong);
}

#[test]
fn t1_maps_match_the_cpu_maps_up_to_edge_pixels() {
    let Some(g) = gpu() else { return };
    // human-walk: skinned on the device from the joints alone (shaders/gpu/skin.wgsl), at a pose mid-stride.
    for (scene, time) in [("drop-sphere", 0.0), ("occlusion", 0.0), ("human-walk", 0.4)] {
        let model = Model::build(&load(scene)).unwrap();
        let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
        let body = Arc::new(model.body.at(time));
        assert_eq!(t1.skins_on_device(), scene == "human-walk", "{scene}");
        let (s, mut next, mut c) = (model.initial_state(), model.initial_state(), Contacts::default());
        step_from(
            &mut t1,
            &model,
            &s,
            &mut next,
            &Control { body: Some(body.clone().into()), body_moved: time > 0.0, body_velocity: None, record_rays: false, readback: true },
            &mut c,
        )
        .unwrap();
        let gpu_maps = t1.last_maps().expect("t1 made maps");
        let cpu_maps = DepthNormalMaps::render(&body.mesh, camera_box(&body, model.collision.offset), model.view_axis, model.collision.map_resolution);
        assert_eq!(gpu_maps.bounds, cpu_maps.bounds);
        let res = cpu_maps.resolution as i64;
        for (name, gd, cd, gn, cn) in [
            ("front", &gpu_maps.front_depth, &cpu_maps.front_depth, &gpu_maps.front_normal, &cpu_maps.front_normal),
            ("back", &gpu_maps.back_depth, &cpu_maps.back_depth, &gpu_maps.back_normal, &cpu_maps.back_normal),
        ] {
            // An edge pixel: coverage or depth jumps within its 3x3 neighbourhood.
            let edge = |r: i64, col: i64| {
                let d0 = cd[(r * res + col) as usize];
                (-1..=1).any(|dr| {
                    (-1..=1).any(|dc| {
                        let (rr, cc) = (r + dr, col + dc);
                        if rr < 0 || cc < 0 || rr >= res || cc >= res {
                            return false;
                        }
                        let d = cd[(rr * res + cc) as usize];
                        (d >= 1.0) != (d0 >= 1.0) || (d - d0).abs() > 0.01
                    })
                })
            };
            // Largest depth and colour step to a 3x3 neighbour: a rasteriser
            // may sample a point up to 1/16 pixel from the centre (Vulkan
            // asks for at least 4 bits of sub-pixel precision), so a pixel
            // on a steep slope may differ by a sixteenth of its step.
            let steps = |r: i64, col: i64| {
                let k0 = (r * res + col) as usize;
                let (mut depth, mut colour) = (0f32, 0i32);
                for (dr, dc) in (-1..=1).flat_map(|a| (-1..=1).map(move |b| (a, b))) {
                    let (rr, cc) = (r + dr, col + dc);
                    if rr < 0 || cc < 0 || rr >= res || cc >= res {
                        continue;
                    }
                    let k = (rr * res + cc) as usize;
                    depth = depth.max((cd[k] - cd[k0]).abs());
                    colour = colour.max(cn[k].iter().zip(&cn[k0]).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap_or(0));
                }
                (depth, colour)
            };
            let (mut interior, mut bad, mut depth_bad, mut normal_bad, mut max_dd, mut max_dn) = (0, 0, 0, 0, 0f32, 0i32);
            let mut examples = Vec::new();
            for r in 0..res {
                for col in 0..res {
                    if edge(r, col) {
                        continue;
                    }
                    let k = (r * res + col) as usize;
                    interior += 1;
                    let dn = gn[k].iter().zip(&cn[k]).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap_or(0);
                    let dd = (gd[k] - cd[k]).abs();
                    max_dd = max_dd.max(dd);
                    max_dn = max_dn.max(dn);
                    let (depth_step, colour_step) = steps(r, col);
                    let (depth_far, normal_far) = (dd > 1e-5 + depth_step / 16.0, dn > 2 + (colour_step + 15) / 16);
                    depth_bad += depth_far as usize;
                    normal_bad += normal_far as usize;
                    if depth_far || normal_far {
                        bad += 1;
                        if examples.len() < 6 {
                            examples.push(format!("(row {r}, col {col}): depth gpu {} cpu {}, normal gpu {:?} cpu {:?}", gd[k], cd[k], gn[k], cn[k]));
                        }
                    }
                }
            }
            assert!(interior > 1000);
            assert_eq!(
                bad, 0,
                "{scene} {name}: {bad} of {interior} non-edge pixels differ ({depth_bad} in depth, max {max_dd:.3e}; {normal_bad} in normal, max {max_dn}); e.g. {}",
                examples.join("; ")
            );
        }
    }
}

/// The velocity maps t1 renders hold what the CPU rasteriser's hold: a
/// keyframed body (its vertices' velocities uploaded) and the walking human
/// (skinned on the device, its velocity from the joints' rates of change
/// over the step), compared at pixels whose 3x3 neighbourhood is drawn.
#[test]
fn t1_velocity_maps_match_the_cpu_velocity_maps_on_moving_bodies() {
    let Some(g) = gpu() else { return };
    for (scene, time) in [("moving-body", 0.4), ("human-walk", 0.4)] {
        let model = Model::build(&load(scene)).unwrap();
        let dt = model.sim.dt;
        let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
        let (mut s, mut next, mut c) = (model.initial_state(), model.initial_state(), Contacts::default());
        // A step ending at time + 3 dt, then one ending at time, each from a
        // state that says when it starts: the device skins the step's start
        // at that time, not at the previous upload's end.
        for end in [time + 3.0 * dt, time] {
            s.time = end - dt;
            let body = Arc::new(model.body.at(end));
            let velocity = clothbench::technique::body_velocity_over(&model, &model.body.at(end - dt), &body, end - dt);
            let control = Control { body: Some(body.into()), body_moved: true, body_velocity: Some(velocity), record_rays: false, readback: true };
            step_from(&mut t1, &model, &s, &mut next, &control, &mut c).unwrap();
        }
        let gpu_maps = t1.last_maps().expect("t1 made maps");
        let body = model.body.at(time);
        let velocity = clothbench::technique::body_velocity_over(&model, &model.body.at(time - dt), &body, time - dt).per_vertex(&body.mesh);
        let cpu_maps = DepthNormalMaps::render_moving(
            &body.mesh,
            Some(&velocity),
            camera_box(&body, model.collision.offset),
            model.view_axis,
            model.collision.map_resolution,
        );
        let speed = velocity.iter().map(|v| v.length()).fold(0.0, f64::max);
        let res = cpu_maps.resolution as i64;
        for (name, gv, cv, cn) in [
            ("front", &gpu_maps.front_velocity, &cpu_maps.front_velocity, &cpu_maps.front_normal),
            ("back", &gpu_maps.back_velocity, &cpu_maps.back_velocity, &cpu_maps.back_normal),
        ] {
            assert_eq!(gv.len(), cv.len(), "{scene} {name}: t1 hands out the velocity maps of a moving body");
            let at = |v: &[[f32; 3]], k: usize| glam::Vec3::from_array(v[k]).as_dvec3();
            let (mut compared, mut worst) = (0, 0.0f64);
            for r in 1..res - 1 {
                for col in 1..res - 1 {
                    let k = (r * res + col) as usize;
                    let neighbours: Vec<usize> = (-1..=1).flat_map(|a| (-1..=1).map(move |b| ((r + a) * res + col + b) as usize)).collect();
                    if neighbours.iter().any(|&q| cn[q][3] == 0) {
                        continue;
                    }
                    // A rasteriser may sample up to 1/16 pixel from the centre.
                    let step = neighbours.iter().map(|&q| (at(cv, q) - at(cv, k)).length()).fold(0.0, f64::max);
                    let d = (at(gv, k) - at(cv, k)).length();
                    worst = worst.max(d);
                    assert!(d <= step / 8.0 + 1e-3 * speed + 1e-5, "{scene} {name} (row {r}, col {col}): gpu {:?} cpu {:?}", gv[k], cv[k]);
                    compared += 1;
                }
            }
            eprintln!("{scene} {name}: {compared} pixels, worst {worst:.2e} m/s (fastest vertex {speed:.3} m/s)");
            assert!(compared > 1000 && speed > 0.01, "{scene} {name}: {compared} pixels compared, fastest vertex {speed} m/s");
        }
    }
}

/// t1 carries the sheet with the sliding sphere as the reference's image
/// method does (tests/surface_velocity.rs): its response is relative to the
/// velocity maps' surface velocity; within the offset (cameras looking
/// down) it rides along.
#[test]
fn t1_carries_the_sheet_with_the_sliding_sphere_as_the_cpu_image_method_does() {
    let Some(g) = gpu() else { return };
    t1_follows_the_sliding_sphere_as_the_reference_does(&g, &sliding_sphere_for_image_space(), 0.27);
}

/// The same with the paper's inside-only test, under which the sheet is
/// dragged rather than carried. Full size beside the case above (80 s on
/// lavapipe): in the tier `cargo test --release -- --ignored`, and on the
/// GPU machine (scripts/gpu-run.sh runs every test).
#[test]
#[ignore = "second full-length slide on lavapipe (80 s): the tier run by `cargo test --release -- --ignored`"]
fn t1_drags_the_sheet_with_the_sliding_sphere_under_the_inside_only_test_as_the_reference_does() {
    let Some(g) = gpu() else { return };
    t1_follows_the_sliding_sphere_as_the_reference_does(&g, SLIDING_SPHERE, 0.08);
}

/// t1 and the reference's image method on the sliding sphere `text`:
/// t1's sheet ends at mean x past `least` (m) and within 3 cm of the reference's.
fn t1_follows_the_sliding_sphere_as_the_reference_does(g: &Arc<GpuContext>, text: &str, least: f64) {
    let mean = |x: &[glam::DVec3]| x.iter().copied().sum::<glam::DVec3>().x / x.len() as f64;
    let model = Model::build(&from_text(text)).unwrap();
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let gpu = clothbench::runner::run(&model, &mut t1, &mut clothbench::runner::NoObserver, clothbench::runner::RunOptions::new(1700)).unwrap();
    let (_, cpu) = run_scene(&from_text(text), CollisionMethod::Image, 1700);
    let (a, b) = (mean(&gpu.state.x), mean(&cpu.state.x));
    let test = model.collision.image_contact;
    eprintln!("{test:?}: mean x after the slide: t1 {a:.3} m, cpu {b:.3} m (the sphere moved 0.3 m)");
    assert!(a > least, "{test:?}: t1 carries the sheet along: mean x {a:.3} m (at least {least}; 0.02 without velocity maps)");
    assert!((a - b).abs() < 0.03, "{test:?}: t1 {a:.3} m against the reference's {b:.3} m");
}

/// The shipped walk on t1: the skirt sews shut on the walking body, its
/// maps skinned and their velocity drawn on the device, and ends within
/// tau + 1%, as on the cpu (tests/surface_velocity.rs). The whole walk (95 s
/// on lavapipe): in the tier and on the GPU machine; CI keeps t1's steps on
/// the walking human against single steps
/// (t1_batches_a_walking_human_from_its_joints_as_single_steps_with_whole_poses_do).
#[test]
#[ignore = "the whole walk on lavapipe (95 s): the tier run by `cargo test --release -- --ignored`"]
fn t1_closes_every_seam_of_the_walking_skirt_within_tau_plus_one_percent() {
    let Some(g) = gpu() else { return };
    let loaded = load("human-walk");
    let model = Model::build(&loaded).unwrap();
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let out = clothbench::runner::run(&model, &mut t1, &mut clothbench::runner::NoObserver, clothbench::runner::RunOptions::new(model.sim.steps)).unwrap();
    let s = &out.summary;
    eprintln!("t1 human-walk: {} of {} pairs open, strain at the end {:.4}, closed at {:?} s", s.seams_open, s.seam_pairs, s.final_strain, s.seams_closed_s);
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.seams_open, 0, "{} of {} pairs open (widest {:.3} m)", s.seams_open, s.seam_pairs, s.seam_gap_m);
    assert!(s.final_strain <= model.sim.tau + 0.01, "strain {} at the end", s.final_strain);
}

#[test]
fn t1_runs_through_the_runner_and_replays_its_own_recording() {
    let Some(_) = gpu() else { return };
    let dir = std::env::temp_dir().join(format!("clothbench-t1-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mcap = dir.join("t1.mcap");
    let out = std::process::Command::new(clothbench_bin())
        .args(["run", "skirt", "--technique", "t1", "--collision", "image", "--steps", "200", "--json", "--mcap", mcap.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["technique"], "t1");
    assert_eq!(v["stable"], true);
    // The summary and the recording name the card (issue 49): card 0 here, lavapipe or a GPU.
    assert_eq!(v["card"]["ordinal"], 0, "{v}");
    assert!(v["card"]["name"].as_str().is_some_and(|n| !n.is_empty()), "{v}");
    let rec = clothbench::record::reader::read(&mcap).unwrap();
    assert!(rec.description.device.contains("card 0"), "{}", rec.description.device);
    let report = clothbench::replay::replay(&rec, None, 1e-6, &dir).unwrap();
    assert!(report.first_divergence.is_none(), "{:?}", report.first_divergence);
    // Against the CPU reference: a looser tolerance (f32 vs f64), on a scene
    // without a body. With one, cpu rasterises its own maps, which differ
    // from the GPU's at the sub-pixel level (on NVIDIA: the skirt parts by
    // 1 cm at step 140), so contacts near silhouettes differ.
    let hang = dir.join("hang.mcap");
    let out = std::process::Command::new(clothbench_bin())
        .args(["run", "hang", "--technique", "t1", "--steps", "400", "--record-every", "10", "--mcap", hang.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rec = clothbench::record::reader::read(&hang).unwrap();
    let report = clothbench::replay::replay(&rec, Some("cpu"), 2e-4, &dir).unwrap();
    assert!(report.compared_steps >= 40, "{report:?}");
    assert!(report.first_divergence.is_none(), "{:?}", report.first_divergence);
}

#[test]
fn t1_without_an_adapter_fails_at_once_with_a_clear_message() {
    // DX12 does not exist on Linux: no adapter can be found.
    let t0 = std::time::Instant::now();
    let out =
        std::process::Command::new(clothbench_bin()).env("WGPU_BACKEND", "dx12").args(["run", "hang", "--technique", "t1", "--steps", "5"]).output().unwrap();
    assert_eq!(out.status.code(), Some(4), "no device: unavailable");
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("no wgpu adapter found") && e.contains("DX12"), "{e}");
    assert!(t0.elapsed() < std::time::Duration::from_secs(60), "it must not hang");
}

#[test]
fn t1_bench_states_its_floor_from_the_measured_bandwidth() {
    let Some(g) = gpu() else { return };
    let bw = g.stream_bandwidth().unwrap();
    assert!(bw.bytes_per_s.is_finite() && bw.bytes_per_s > 0.0, "{bw:?}");
    let dir = std::env::temp_dir().join(format!("clothbench-t1-bench-{}", std::process::id()));
    let out = std::process::Command::new(clothbench_bin())
        .args(["bench", "--techniques", "cpu,t1", "--sizes", "8", "--iters", "3", "--warmup", "1", "--out", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(dir.join("bench.csv")).unwrap();
    assert!(text.contains("# measured stream-copy bandwidth"), "{text}");
    let (header, rows) = csv_rows(&dir.join("bench.csv"));
    assert_eq!(rows.len(), 2, "{text}");
    for row in &rows {
        let (floor, encode) = (col(&header, row, "floor_ms"), col(&header, row, "host_encode_us"));
        if row[0] == "t1" {
            assert!(floor.parse::<f64>().unwrap() > 0.0, "t1 floor in {row:?}");
            // The physical floor (x, v once each way, plus texels) lies under the kernels' own.
            let physical: f64 = col(&header, row, "physical_floor_ms").parse().unwrap();
            assert!(physical > 0.0 && physical < floor.parse::<f64>().unwrap(), "physical floor in {row:?}");
            let ratio: f64 = col(&header, row, "times_physical_floor").parse().unwrap();
            assert!(ratio >= col(&header, row, "times_floor").parse::<f64>().unwrap(), "{row:?}");
            assert!(encode.parse::<f64>().unwrap() > 0.0, "t1 host encode time in {row:?}");
        } else {
            assert!(floor.is_empty(), "no GPU floor for cpu: {row:?}");
            assert!(col(&header, row, "physical_floor_ms").is_empty(), "no physical floor for cpu: {row:?}");
            assert!(encode.is_empty(), "no host encode time for cpu: {row:?}");
        }
    }
}

/// Guards the accuracy run of 2026-12-15 on an H100: it made one wgpu
/// instance and device per t1 configuration, and after 30 the NVIDIA driver
/// found no Vulkan driver for the 31st (24 of 54 rows "no adapter"). Every t1
/// a process makes shares the one device.
#[test]
fn t1_techniques_of_one_process_share_one_device() {
    let Some(shared) = gpu() else { return };
    let before = clothbench::gpu::devices_opened();
    let model = Model::build(&load("drop-sphere")).unwrap();
    for name in ["t1", "t1-unfused"].iter().cycle().take(40) {
        let mut t = clothbench::make_technique(name, &model, CollisionMethod::Image).unwrap_or_else(|e| panic!("{name}: {e}"));
        let s = steps_from(&model, t.as_mut(), model.initial_state(), 2, |_| {});
        assert_eq!(s.step, 2);
    }
    let opened = clothbench::gpu::devices_opened() - before;
    assert_eq!(opened, 0, "40 t1 techniques opened {opened} devices beside the shared one");
    assert!(Arc::ptr_eq(&shared, &GpuContext::shared().unwrap()));
}

/// Guards t1 on a machine whose only adapter is OpenGL: it panicked with a
/// wgpu validation error (GLSL cannot load depth textures). Wherever GL is
/// found or not, t1 is unavailable with the reason, exit 4, no panic.
#[test]
fn t1_on_the_gl_backend_is_unavailable_with_the_reason_not_a_panic() {
    let out = std::process::Command::new(clothbench_bin())
        .env("WGPU_BACKEND", "gl")
        .args(["run", "drop-sphere", "--technique", "t1", "--steps", "3"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    // The reason depends on the machine: shaders GL cannot compile (Mesa),
    // no adapter, or a GL device that cannot be opened (NVIDIA's headless
    // EGL on the GPU machine: "Parent device is lost").
    assert!(e.contains("technique `t1` is not available"), "{e}");
    assert!(e.contains("cannot run t1's shaders") || e.contains("no wgpu adapter found") || e.contains("could not give a device"), "{e}");
    eprintln!("{e}");
}

/// t1 and each of its ablations reports, records and replays under its own
/// registry name (t1-tile never as t1).
#[test]
fn every_t1_entry_reports_records_and_replays_under_its_own_name() {
    if gpu().is_none() {
        return;
    }
    for spec in clothbench::registry::TECHNIQUES.iter().filter(|t| t.name == "t1" || t.ablation_of == Some("t1")) {
        assert_identity_round_trip(spec.name, "hang");
    }
}

/// A walking human in a batch (`advance`) takes only its joints each step
/// (`BodyModel::joints_only_at`): the same steps as single steps given the
/// whole skinned pose.
#[test]
fn t1_batches_a_walking_human_from_its_joints_as_single_steps_with_whole_poses_do() {
    let Some(g) = gpu() else { return };
    let model = Model::build(&load("human-walk")).unwrap();
    let steps = 30;
    let s0 = model.initial_state();
    let quiet = Control { body: Some(model.body.at(0.0).into()), body_moved: true, body_velocity: None, record_rays: false, readback: false };
    let mut batched = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    batched.upload(&model, &s0).unwrap();
    batched.advance(&model, steps, &quiet).unwrap();
    let mut a = s0.clone();
    batched.download(&model, &mut a, &mut Contacts::default()).unwrap();
    let mut single = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    single.upload(&model, &s0).unwrap();
    for k in 0..steps {
        let t = (k + 1) as f64 * model.sim.dt;
        let whole = Control { body: Some(model.body.at(t).into()), body_moved: true, body_velocity: None, record_rays: false, readback: false };
        single.step(&model, &whole).unwrap();
    }
    let mut b = s0.clone();
    single.download(&model, &mut b, &mut Contacts::default()).unwrap();
    let worst = a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    let moved = a.x.iter().zip(&s0.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    assert!(moved > 1e-4, "the skirt should move in {steps} steps ({moved} m)");
    assert_eq!(worst, 0.0, "batched and single steps differ by {worst} m");
}

/// A pattern piece (a hexagon with a square hole, meshed irregularly, its
/// stretch springs in greedy colour classes) dropped onto a sphere.
const PATTERN_DROP: &str = r#"description = "a pattern piece dropped onto a sphere"
[simulation]
dt = 0.001
steps = 300
[collision]
method = "image"
offset = 0.002
map_resolution = 256
[[cloth]]
name = "hexagon"
stretch = 40.0
bend = 1.0
damping = 0.0005
origin = [0.0, 0.26, 0.0]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, -1.0]
[cloth.pattern]
outline = [[0.3, 0.0], [0.15, 0.26], [-0.15, 0.26], [-0.3, 0.0], [-0.15, -0.26], [0.15, -0.26]]
holes = [[[-0.04, -0.04], [0.04, -0.04], [0.04, 0.04], [-0.04, 0.04]]]
edge_length = 0.03
density = 0.2
[body]
kind = "sphere"
center = [0.0, 0.0, 0.0]
radius = 0.2
"#;

#[test]
fn t1_takes_each_step_as_the_cpu_reference_does_on_a_pattern_piece() {
    let Some(g) = gpu() else { return };
    let scene = common::from_text(PATTERN_DROP);
    let model = Model::build(&scene).unwrap();
    assert!(!model.all_grid());
    let l = lockstep_on(&scene, 300, CollisionMethod::Image, |model| Box::new(WgpuTechnique::new(g.clone(), model, CollisionMethod::Image).unwrap()));
    l.assert_agrees("pattern drop", 0.02, 1e-2);
    // Whole runs side by side until contact: the irregular springs and their classes as the reference's.
    let (_, tr) = side_by_side_on(&g, &scene, 300);
    eprintln!("trajectory pattern drop: {}", tr.describe(300));
    assert!(tr.max_before_contact < 1e-4, "t1 and cpu part by {} m before contact", tr.max_before_contact);
}

/// A free sheet with gravity from 30.5 ms (dt 1 ms: on from step 30).
const SEW_THEN_FALL: &str = r#"description = "a free sheet, gravity on after 30.5 ms"
[simulation]
dt = 0.001
steps = 100
gravity_from = 0.0305
[[cloth]]
name = "sheet"
grid = [8, 8]
spacing = 0.02
origin = [0.0, 1.0, 0.0]
u_axis = [1.0, 0.0, 0.0]
v_axis = [0.0, 0.0, -1.0]
mass = 0.05
stretch = 40.0
shear = 10.0
bend = 1.0
"#;

/// Gravity switching on mid-run reaches t1 at the step it does the
/// reference, batches included (they end at the switch): the sheet's fall
/// after 100 steps is the reference's, 70 steps of gravity, not 100 nor a
/// batch boundary's.
#[test]
fn t1_switches_gravity_on_at_the_reference_s_step_inside_its_batches() {
    let Some(g) = gpu() else { return };
    let model = Model::build(&common::from_text(SEW_THEN_FALL)).unwrap();
    assert_eq!(model.steps_before_phase_changes(0), 30);
    let control = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let fall = |t: &mut dyn Technique| {
        let mut s = model.initial_state();
        advance_from(t, &model, &mut s, 100, &control).unwrap();
        model.rest_positions[0].y - s.x[0].y
    };
    let mut cpu = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    let reference = fall(cpu.as_mut());
    // Symplectic Euler from rest: after n kicks of g dt, x falls g dt^2 n(n+1)/2.
    let expected = 9.81 * 1e-6 * 70.0 * 71.0 / 2.0;
    assert!((reference - expected).abs() < 1e-9, "the reference fell {reference} m, gravity for 70 steps gives {expected}");
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let got = fall(&mut t1);
    assert!((got - reference).abs() < 1e-5, "t1 fell {got} m, the reference {reference} m");
}

/// Held edges reach t1 as the reference holds them, and the release at
/// the step it lets go, batches included: after 400 steps (released at 200)
/// every vertex is where the reference has it.
#[test]
fn t1_holds_and_releases_an_edge_at_the_reference_s_step() {
    let Some(g) = gpu() else { return };
    let model = Model::build(&common::from_text(common::HELD_SHEET)).unwrap();
    let control = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let run = |t: &mut dyn Technique| {
        let mut s = model.initial_state();
        advance_from(t, &model, &mut s, 400, &control).unwrap();
        s
    };
    let mut cpu = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    let reference = run(cpu.as_mut());
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let got = run(&mut t1);
    let worst = got.x.iter().zip(&reference.x).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
    assert!(worst < 1e-4, "t1 parts from the reference by {worst} m");
    let top = model.holds[0].vertex as usize;
    assert!(reference.x[top].y < 1.28, "released, the top edge fell: {}", reference.x[top].y);
}

/// t1 sews the GarmentCode skirt (image collision): every seam closed
/// within 0.12 s as on the cpu (0.033 s), stable. Image space leaves some
/// vertices inside the body while the panels fly together at metres per
/// second (25 of 1,800 after 400 steps on lavapipe): reported, not a failure here.
#[test]
fn t1_sews_the_garmentcode_skirt() {
    let Some(g) = gpu() else { return };
    let model = Model::build(&load("gc-skirt")).unwrap();
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let out = clothbench::runner::run(&model, &mut t1, &mut clothbench::runner::NoObserver, clothbench::runner::RunOptions::new(400)).unwrap();
    let s = &out.summary;
    assert!(s.stable, "{:?}", s.blowup);
    assert_eq!(s.seams_open, 0, "{} of {} open after 400 steps", s.seams_open, s.seam_pairs);
    assert!(s.seams_closed_s.is_some_and(|t| t < 0.12), "{:?}", s.seams_closed_s);
    eprintln!("t1 gc-skirt: {} vertices inside the body after 400 steps, deepest {:.1} mm", s.penetrating, s.max_penetration_m * 1e3);
}

/// `scene` on t1 (image collision) through its zero-gravity sewing: stable,
/// every seam closed by its end.
fn t1_sews_shut_in_zero_gravity(g: &Arc<GpuContext>, scene: &str) {
    let model = Model::build(&load(scene)).unwrap();
    let steps = (model.sim.gravity_from / model.sim.dt).round() as u64;
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let out = clothbench::runner::run(&model, &mut t1, &mut clothbench::runner::NoObserver, clothbench::runner::RunOptions::new(steps)).unwrap();
    let s = &out.summary;
    eprintln!(
        "t1 {scene}: seams closed at {:?} s, {} vertices inside the body after {steps} steps, strain {:.3}",
        s.seams_closed_s, s.penetrating, s.final_strain
    );
    assert!(s.stable, "{scene}: {:?}", s.blowup);
    assert_eq!(s.seams_open, 0, "{scene}: {} of {} open after {steps} steps", s.seams_open, s.seam_pairs);
}

/// t1 sews the GarmentCode shirt (image collision; sewing damped as the
/// scene asks): every seam closed by the end of its zero-gravity sewing, as
/// on the cpu (0.29 s by exact), stable.
#[test]
fn t1_sews_the_garmentcode_shirt() {
    let Some(g) = gpu() else { return };
    t1_sews_shut_in_zero_gravity(&g, "gc-shirt");
}

/// t1 sews the GarmentCode dress (image collision; sewing damped as the
/// scene asks): every seam closed, darts and junctions too, by the end of
/// its zero-gravity sewing, as on the cpu (0.27 s by exact), stable.
#[test]
fn t1_sews_the_garmentcode_dress() {
    let Some(g) = gpu() else { return };
    t1_sews_shut_in_zero_gravity(&g, "gc-dress");
}

/// Sewing damping (extra viscous damping while gravity is off) reaches t1
/// as the reference takes it, and stops where gravity starts: two strips
/// pulled together by their seam in zero gravity for 30 steps, then falling.
#[test]
fn t1_damps_the_sewing_as_the_reference_does() {
    let Some(g) = gpu() else { return };
    let strip = |name: &str, y: f64| common::grid_strip(name, [6, 6], 0.02, [0.0, y, 0.0]);
    let text = format!(
        "description = \"two strips sewn with damping\"\n[simulation]\ndt = 0.001\nsteps = 100\ngravity_from = 0.0305\nsewing_damping = 300.0\n{}{}[[seam]]\na = {{ cloth = \"a\", edge = \"j0\" }}\nb = {{ cloth = \"b\", edge = \"j_max\" }}\n",
        strip("a", 0.0),
        strip("b", -0.2)
    );
    let model = Model::build(&common::from_text(&text)).unwrap();
    let control = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let run = |t: &mut dyn Technique, model: &Model| {
        let mut s = model.initial_state();
        advance_from(t, model, &mut s, 100, &control).unwrap();
        s
    };
    let mut cpu = clothbench::make_technique("cpu", &model, CollisionMethod::Exact).unwrap();
    let reference = run(cpu.as_mut(), &model);
    let mut t1 = WgpuTechnique::new(g.clone(), &model, CollisionMethod::Image).unwrap();
    let got = run(&mut t1, &model);
    let gap = |a: &clothbench::model::State, b: &clothbench::model::State| a.x.iter().zip(&b.x).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
    let apart = gap(&reference, &got);
    // The same run undamped, on both: t1's f32 parting from the reference sets the scale.
    let undamped = Model::build(&common::from_text(&text.replace("sewing_damping = 300.0\n", ""))).unwrap();
    let mut cpu = clothbench::make_technique("cpu", &undamped, CollisionMethod::Exact).unwrap();
    let free = run(cpu.as_mut(), &undamped);
    let mut t1 = WgpuTechnique::new(g.clone(), &undamped, CollisionMethod::Image).unwrap();
    let floor = gap(&free, &run(&mut t1, &undamped));
    let effect = gap(&reference, &free);
    eprintln!("sewing damping: t1 vs cpu {apart:.2e} m (undamped {floor:.2e} m); the damping moves the strips {effect:.2e} m");
    assert!(effect > 1e-2, "the damping changed the motion by only {effect} m");
    assert!(apart < 0.01 * effect && apart < 10.0 * floor.max(1e-6), "t1 parts from the reference by {apart} m");
}
