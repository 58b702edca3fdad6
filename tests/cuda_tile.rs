//! The CUDA tile-resident step (kernels/cloth/tile.cuh's `tile_dispatch`, the
//! sequence of stages the `tile_step` kernel runs), compiled for the CPU by
//! build.rs and run tile after tile, against one step of the f64 reference
//! from the same state: f32 against f64, within f32 rounding; and a halo
//! one cell short of src/backends/gpu/tile.rs's is shown to be wrong.
mod common;
use clothbench::collision::image::{camera_box, DepthNormalMaps};
use clothbench::collision::Contacts;
use clothbench::cpu::CpuTechnique;
use clothbench::cuda::{MapParams, StepParams};
use clothbench::gpu::layout::{positions, vec4s, ClothLayout, LimitLink};
use clothbench::gpu::tile::{dispatches, grid, TileGrid, TileLaunch, TileShape};
use clothbench::model::{Model, State};
use clothbench::scene::{CollisionMethod, Integrator};
use clothbench::technique::{step_from, Control};
use common::*;
use glam::DVec3;
use std::sync::Arc;

// kernels/host_check.cpp
extern "C" {
    fn cb_tile_layout_sizes(out: *mut u32);
    fn cb_tile_dispatch(
        p: *const StepParams,
        m: *const MapParams,
        front_depth: *const f32,
        back_depth: *const f32,
        front_normal: *const u8,
        back_normal: *const u8,
        has_maps: u32,
        x_in: *const f32,
        v_in: *const f32,
        x_out: *mut f32,
        v_out: *mut f32,
        reported: *mut u32,
        limit_links: *const LimitLink,
        g: *const TileGrid,
        d: *const TileLaunch,
        tiles_u: u32,
        tiles_v: u32,
    );
    fn cb_tile_ops_take(out: *mut u32, capacity: u32) -> u32;
}

/// Positions (m) and velocities (m/s) after one step of the CUDA tile
/// step's dispatches `launches` from `s`, run on the CPU, and the reported flags.
fn tile_step(model: &Model, s: &State, maps: Option<&DepthNormalMaps>, launches: &[TileLaunch]) -> (Vec<DVec3>, Vec<DVec3>, Vec<u32>) {
    let g = grid(model).expect("a plain grid piece");
    let layout = ClothLayout::build(model).unwrap();
    let n = model.vertex_count();
    let p = StepParams::for_model(model, layout.spring_slots);
    let m = maps.map_or(MapParams::default(), |m| MapParams {
        resolution: m.resolution,
        view_axis: m.view_axis as u32,
        box_min: m.bounds.min.as_vec3().to_array(),
        box_max: m.bounds.max.as_vec3().to_array(),
        // The tile steps' scenes have bodies at rest: no velocity planes.
        ..Default::default()
    });
    let none = (vec![0f32; 1], vec![[0u8; 4]; 1]);
    let (fd, bd, fnm, bnm) = match maps {
        Some(m) => (&m.front_depth, &m.back_depth, &m.front_normal, &m.back_normal),
        None => (&none.0, &none.0, &none.1, &none.1),
    };
    let mut x = positions(&s.x, model);
    let mut v = vec4s(&s.v);
    let (mut x_out, mut v_out) = (x.clone(), v.clone());
    let mut reported = vec![0u32; n];
    for d in launches {
        let tiles = (g.dims[0].div_ceil(d.tile as u32), g.dims[1].div_ceil(d.tile as u32));
        // SAFETY: x and v hold n vec4s each, as do x_out and v_out;
        // limit_links holds LIMIT_COLOURS * n links; the maps hold
        // resolution² texels each (4 bytes a normal texel) and are read only
        // when has_maps; the structs are the header's (layout test below).
        unsafe {
            cb_tile_dispatch(
                &p,
                &m,
                fd.as_ptr(),
                bd.as_ptr(),
                fnm.as_ptr() as *const u8,
                bnm.as_ptr() as *const u8,
                maps.is_some() as u32,
                x.as_ptr() as *const f32,
                v.as_ptr() as *const f32,
                x_out.as_mut_ptr() as *mut f32,
                v_out.as_mut_ptr() as *mut f32,
                reported.as_mut_ptr(),
                layout.limit_links.as_ptr(),
                &g,
                d,
                tiles.0,
                tiles.1,
            );
        }
        std::mem::swap(&mut x, &mut x_out);
        std::mem::swap(&mut v, &mut v_out);
    }
    let d3 = |a: &[[f32; 4]]| a.iter().map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)).collect();
    (d3(&x), d3(&v), reported)
}

fn launches(model: &Model, shape: TileShape) -> Vec<TileLaunch> {
    let side = shape.side(&grid(model).unwrap());
    let classes = model.step_plan(CollisionMethod::Image).limit_classes;
    dispatches(shape, model.sim.velocity_passes, model.sim.velocity_modification).unwrap().iter().map(|d| d.launch(side, classes.clone())).collect()
}

/// The op codes the host build of `tile_dispatch` logged since the last call.
fn tile_ops_done() -> Vec<u32> {
    let mut out = vec![0u32; 4096];
    // SAFETY: out holds 4096 u32s and the capacity says so.
    let n = unsafe { cb_tile_ops_take(out.as_mut_ptr(), out.len() as u32) } as usize;
    assert!(n <= out.len(), "{n} ops logged");
    out.truncate(n);
    out
}

/// The tile kernel hard-codes its order (forces, moves and collision, then
/// each pass's classes): on every shipped scene it runs on, with every
/// shape, the ops its dispatches perform are the step plan's, in order.
#[test]
fn the_cuda_tile_step_performs_the_plan_on_every_shipped_scene_it_takes() {
    let mut checked = Vec::new();
    for name in shipped() {
        let model = Model::build(&load(&name)).unwrap();
        let Ok(_) = grid(&model) else { continue };
        let body = model.body.is_present().then(|| model.body.at(0.0));
        let maps = body.as_ref().map(|b| DepthNormalMaps::render(&b.mesh, camera_box(b, model.collision.offset), model.view_axis, 32));
        let plan = model.step_plan(CollisionMethod::Image);
        for (tile, per) in SHAPES {
            let shape = TileShape::tiled("test", tile, per);
            tile_ops_done();
            tile_step(&model, &model.initial_state(), maps.as_ref(), &launches(&model, shape));
            assert_eq!(
                tile_ops_done(),
                plan.op_codes(),
                "{name}, {tile}x{tile} tiles, {per} passes a dispatch: the tile kernel's ops against the plan {:?}",
                plan.ops
            );
        }
        checked.push(name);
    }
    eprintln!("tile order checked on {checked:?}");
    assert!(checked.len() >= 3, "only {checked:?} run tile-resident");
}

/// Random velocities up to `speed` m/s and displacements up to a fifth of
/// the spacing on every free vertex: every spring pulls, and velocity
/// modification acts on every spring of every pass.
fn shaken(model: &Model, speed: f64) -> State {
    let mut s = model.initial_state();
    let spacing = model.scene.scene.cloths[0].spacing;
    let mut r = Lcg(11);
    for i in 0..s.v.len() {
        if !model.is_pinned(i) {
            s.v[i] = DVec3::new(r.next(), r.next(), r.next()) * speed;
            s.x[i] += DVec3::new(r.next(), r.next(), r.next()) * 0.2 * spacing;
        }
    }
    s
}

/// Largest position (m) and velocity (m/s) differences, and the vertices
/// beyond `rounding`.
fn differences(a: (&[DVec3], &[DVec3]), b: (&[DVec3], &[DVec3]), rounding: (f64, f64)) -> (f64, f64, usize) {
    let mut out = (0.0f64, 0.0f64, 0usize);
    for i in 0..a.0.len() {
        let (dx, dv) = ((a.0[i] - b.0[i]).length(), (a.1[i] - b.1[i]).length());
        out.0 = out.0.max(dx);
        out.1 = out.1.max(dv);
        out.2 += (dx > rounding.0 || dv > rounding.1) as usize;
    }
    out
}

/// (tile side, passes a dispatch); tile 0: the whole piece in one region, halo 0.
const SHAPES: [(u32, u32); 5] = [(16, 1), (8, 1), (8, 2), (16, 4), (0, 1000)];
/// f32 rounding on a step: positions of about 1 m, velocity changes divided by dt.
const ROUNDING: (f64, f64) = (1e-6, 1e-3);

#[test]
fn the_tile_structs_match_the_header() {
    let mut sizes = [0u32; 2];
    // SAFETY: writes two u32s.
    unsafe { cb_tile_layout_sizes(sizes.as_mut_ptr()) };
    assert_eq!(sizes, [std::mem::size_of::<TileGrid>() as u32, std::mem::size_of::<TileLaunch>() as u32]);
}

/// A shaken hang (tethers to pins, no body), with symplectic Euler and with
/// forward Euler: one step of every tile shape within f32 rounding of the
/// reference's step; a velocity-modification halo one cell short is not.
#[test]
fn the_cuda_tile_step_takes_the_reference_step_on_a_shaken_pinned_cloth() {
    let mut forward = load("hang");
    forward.scene.simulation.integrator = Integrator::ForwardEuler;
    for (what, loaded) in [("hang", load("hang")), ("hang, forward Euler", forward)] {
        let model = Model::build(&loaded).unwrap();
        assert!(model.limit_colour_offsets[1] > 0, "hang has tethers");
        let control = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: true };
        let mut reference = CpuTechnique::new(&model, CollisionMethod::Image);
        for speed in [2.0, 30.0] {
            let s = shaken(&model, speed);
            let mut expected = s.clone();
            step_from(&mut reference, &model, &s, &mut expected, &control, &mut Contacts::default()).unwrap();
            // From a step > 0: no half kick (the tile step runs batched steps only).
            assert!(model.sim.integrator != Integrator::Verlet);
            for (tile, per) in SHAPES {
                let shape = TileShape::tiled("test", tile, per);
                let (x, v, _) = tile_step(&model, &s, None, &launches(&model, shape));
                let d = differences((&expected.x, &expected.v), (&x, &v), ROUNDING);
                eprintln!("{what}, shaken {speed} m/s, tile {tile}, {per} passes a dispatch: up to {:.2e} m, {:.2e} m/s", d.0, d.1);
                assert_eq!(d.2, 0, "{what}, shaken {speed} m/s, tile {tile}x{per}: {d:?}");
            }
        }
        // The test can see a wrong halo: with no passes, a halo one cell
        // short of the forces' 2 drops bend springs of the tile's edge; with
        // passes, half the passes' halo leaves tile cells depending on cells
        // the region does not hold.
        let s = shaken(&model, 30.0);
        let mut no_passes = model.clone();
        no_passes.sim.velocity_passes = 0;
        let shape = TileShape::tiled("test", 8, 1);
        for (case, m, cut) in [("no passes, halo 1 of 2", &no_passes, 1), ("velocity-modification halos of 3 for 6", &model, 3)] {
            let mut reference = CpuTechnique::new(m, CollisionMethod::Image);
            let mut expected = s.clone();
            step_from(&mut reference, m, &s, &mut expected, &control, &mut Contacts::default()).unwrap();
            let short: Vec<TileLaunch> =
                launches(m, shape).into_iter().map(|l| TileLaunch { halo: if l.head == 1 && l.passes > 0 { l.halo } else { l.halo - cut }, ..l }).collect();
            let (x, v, _) = tile_step(m, &s, None, &short);
            let d = differences((&expected.x, &expected.v), (&x, &v), ROUNDING);
            eprintln!("{what}, {case}: {} vertices beyond rounding, up to {:.2e} m, {:.2e} m/s", d.2, d.0, d.1);
            assert!(d.2 > 0, "{what}, {case}: a short halo made no difference, so the test could not see a wrong halo");
        }
    }
}

/// drop-sphere with softened springs, at steps where the cloth lies on the
/// sphere: the tile step with the reference's own maps takes the reference's
/// step; only a vertex on an f32 rounding edge of a contact decision may differ.
#[test]
fn the_cuda_tile_step_takes_the_reference_step_on_the_sphere() {
    let loaded = soft_drop_sphere();
    let model = Model::build(&loaded).unwrap();
    let body = model.body.at(0.0);
    let maps = Arc::new(DepthNormalMaps::render(&body.mesh, camera_box(&body, model.collision.offset), model.view_axis, model.collision.map_resolution));
    let control = Control { body: Some(body.into()), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let mut reference = CpuTechnique::new(&model, CollisionMethod::Image);
    reference.use_maps(maps.clone());
    let mut s = model.initial_state();
    let (mut checked, mut edge, mut reported) = (0usize, 0usize, 0usize);
    let mut worst = (0.0f64, 0.0f64);
    for step in 0..500 {
        let mut next = s.clone();
        let mut contacts = Contacts::default();
        step_from(&mut reference, &model, &s, &mut next, &control, &mut contacts).unwrap();
        if step >= 300 && step % 10 == 0 {
            for (tile, per) in SHAPES {
                let shape = TileShape::tiled("test", tile, per);
                let (x, v, flags) = tile_step(&model, &s, Some(&maps), &launches(&model, shape));
                let d = differences((&next.x, &next.v), (&x, &v), ROUNDING);
                checked += model.vertex_count();
                edge += d.2;
                worst = (worst.0.max(d.0), worst.1.max(d.1));
                reported += flags.iter().filter(|f| **f == 1).count();
            }
        }
        s = next;
    }
    eprintln!("drop-sphere: {checked} vertex-steps, {edge} beyond rounding, {reported} reported; up to {:.2e} m, {:.2e} m/s", worst.0, worst.1);
    assert!(reported > 1000, "the cloth must lie on the sphere ({reported} vertex-steps reported)");
    assert!(edge as f64 <= 0.002 * checked as f64 && worst.0 < 1e-2, "{edge} of {checked} vertex-steps differ beyond rounding; up to {worst:?}");
}

/// (tile side, Jacobi passes a dispatch) for the Jacobi tests.
const JACOBI_SHAPES: [(u32, u32); 4] = [(16, 16), (8, 1), (8, 3), (16, 4)];

fn jacobi(mut loaded: clothbench::scene::LoadedScene) -> clothbench::scene::LoadedScene {
    loaded.scene.simulation.velocity_modification = clothbench::scene::VelocityModification::Jacobi;
    loaded
}

/// The step the per-launch CUDA kernels take in f32: the tile's head alone
/// (forces, integration, collision), then the model's Jacobi passes one
/// launch each, every vertex's `jacobi_correction` (kernels/cloth/cloth.cuh)
/// from the pass's start, run on the CPU.
fn launch_per_pass(model: &Model, s: &State, maps: Option<&DepthNormalMaps>) -> (Vec<DVec3>, Vec<DVec3>) {
    let mut head = model.clone();
    head.sim.velocity_passes = 0;
    let (x, v, _) = tile_step(&head, s, maps, &launches(&head, TileShape::tiled("head", 16, 1).with_jacobi(1)));
    let layout = ClothLayout::build(model).unwrap();
    let (mut x4, mut v4) = (positions(&x, model), vec4s(&v));
    let (tau, dt) = (model.sim.tau as f32, model.sim.dt as f32);
    let lag = if model.sim.integrator == Integrator::ForwardEuler { 0.0 } else { dt };
    for _ in 0..model.sim.velocity_passes {
        let (mut xn, mut vn) = (x4.clone(), v4.clone());
        for i in 0..x4.len() {
            let dv = host_kernels::jacobi_correction(&x4, &v4, &layout.limit_links, model.limit_classes(), i, tau, dt, lag);
            for k in 0..3 {
                vn[i][k] += dv[k];
                xn[i][k] += dv[k] * lag;
            }
        }
        (x4, v4) = (xn, vn);
    }
    let d3 = |a: &[[f32; 4]]| a.iter().map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)).collect();
    (d3(&x4), d3(&v4))
}

/// Jacobi passes (`velocity_modification = "jacobi"`) in the tile, a whole
/// step with all its passes in one launch where the shape allows: one step
/// from a shaken hang (tethers to pins), with 6 and 8 passes and with
/// forward Euler, is the per-launch kernels' step within f32 rounding, with
/// the plan's ops; Gauss-Seidel passes in its place, or half the halo, are
/// not (the halo is the passes' worst-case reach, one cell each; an error
/// at the region's edge travels that far only through springs past their
/// limit at every pass, and on this cloth 3 cells short still pass). Against the f64 reference's Jacobi
/// step, a vertex may differ beyond f32 rounding only where a spring's
/// correction is zero in one precision and not in the other, changing how
/// many its mean counts: a few percent of them.
#[test]
fn the_cuda_tile_step_takes_the_per_launch_jacobi_step_on_a_shaken_pinned_cloth() {
    let mut forward = jacobi(load("hang"));
    forward.scene.simulation.integrator = Integrator::ForwardEuler;
    let mut eight = jacobi(load("hang"));
    eight.scene.simulation.velocity_passes = 8;
    let control = Control { body: None, body_moved: false, body_velocity: None, record_rays: false, readback: true };
    for (what, loaded) in [("hang", jacobi(load("hang"))), ("hang, 8 passes", eight), ("hang, forward Euler", forward)] {
        let model = Model::build(&loaded).unwrap();
        let plan = model.step_plan(CollisionMethod::Image);
        let mut reference = CpuTechnique::new(&model, CollisionMethod::Image);
        for speed in [2.0, 30.0] {
            let s = shaken(&model, speed);
            let expected = launch_per_pass(&model, &s, None);
            let mut f64_step = s.clone();
            step_from(&mut reference, &model, &s, &mut f64_step, &control, &mut Contacts::default()).unwrap();
            for (tile, per) in JACOBI_SHAPES {
                let shape = TileShape::tiled("test", tile, 1).with_jacobi(per);
                tile_ops_done();
                let (x, v, _) = tile_step(&model, &s, None, &launches(&model, shape));
                assert_eq!(tile_ops_done(), plan.op_codes(), "{what}, {tile}x{per}: the tile kernel's ops against the plan {:?}", plan.ops);
                let d = differences((&expected.0, &expected.1), (&x, &v), ROUNDING);
                let r = differences((&f64_step.x, &f64_step.v), (&x, &v), ROUNDING);
                eprintln!(
                    "{what}, shaken {speed} m/s, tile {tile}, {per} Jacobi passes a dispatch: up to {:.2e} m, {:.2e} m/s from the per-launch step; {} vertices beyond rounding of the f64 step",
                    d.0, d.1, r.2
                );
                assert_eq!(d.2, 0, "{what}, shaken {speed} m/s, tile {tile}x{per}: {d:?}");
                assert!(r.2 * 20 <= model.vertex_count(), "{what}, shaken {speed} m/s, tile {tile}x{per}: {} vertices off the f64 step", r.2);
            }
        }
        let s = shaken(&model, 30.0);
        let expected = launch_per_pass(&model, &s, None);
        let wrong = |launches: Vec<TileLaunch>| {
            let (x, v, _) = tile_step(&model, &s, None, &launches);
            differences((&expected.0, &expected.1), (&x, &v), ROUNDING).2
        };
        let whole = launches(&model, TileShape::tiled("test", 8, 1).with_jacobi(16));
        let gauss_seidel = wrong(whole.iter().map(|l| TileLaunch { jacobi: 0, ..*l }).collect());
        let short = wrong(whole.iter().map(|l| TileLaunch { halo: l.halo / 2, ..*l }).collect());
        eprintln!("{what}: Gauss-Seidel passes instead: {gauss_seidel} vertices off; half the halo: {short}");
        assert!(gauss_seidel > 0 && short > 0, "{what}: the test could not see the wrong method ({gauss_seidel}) or a short halo ({short})");
    }
}

/// drop-sphere with softened springs and Jacobi passes, at steps where the
/// cloth lies on the sphere: the whole step in one tile launch is the
/// per-launch kernels' step within f32 rounding.
#[test]
fn the_cuda_tile_step_takes_the_per_launch_jacobi_step_on_the_sphere() {
    let model = Model::build(&jacobi(soft_drop_sphere())).unwrap();
    let body = model.body.at(0.0);
    let maps = Arc::new(DepthNormalMaps::render(&body.mesh, camera_box(&body, model.collision.offset), model.view_axis, model.collision.map_resolution));
    let control = Control { body: Some(body.into()), body_moved: false, body_velocity: None, record_rays: false, readback: true };
    let mut reference = CpuTechnique::new(&model, CollisionMethod::Image);
    reference.use_maps(maps.clone());
    let shape = TileShape::tiled("test", 16, 1).with_jacobi(16);
    assert_eq!(launches(&model, shape).len(), 1, "the whole step in one launch");
    let mut s = model.initial_state();
    let (mut checked, mut off, mut reported) = (0usize, 0usize, 0usize);
    let mut worst = 0.0f64;
    for step in 0..500 {
        let mut next = s.clone();
        step_from(&mut reference, &model, &s, &mut next, &control, &mut Contacts::default()).unwrap();
        if step >= 300 && step % 20 == 0 {
            let (x, v, flags) = tile_step(&model, &s, Some(&maps), &launches(&model, shape));
            let expected = launch_per_pass(&model, &s, Some(&maps));
            let d = differences((&expected.0, &expected.1), (&x, &v), ROUNDING);
            checked += model.vertex_count();
            off += d.2;
            worst = worst.max(d.0);
            reported += flags.iter().filter(|f| **f == 1).count();
        }
        s = next;
    }
    eprintln!("drop-sphere, Jacobi: {checked} vertex-steps, {off} beyond rounding of the per-launch step, {reported} reported; up to {worst:.2e} m");
    assert!(reported > 100, "the cloth must lie on the sphere ({reported} vertex-steps reported)");
    assert_eq!(off, 0, "{off} of {checked} vertex-steps differ beyond rounding; up to {worst:.2e} m");
}
