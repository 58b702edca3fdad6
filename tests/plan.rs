//! One step, written once (issue 33): the model's step plan is the order
//! every backend follows. The cpu reference's executed ops, and t1's
//! dispatches (per-stage, fused and tile-resident), are checked against it
//! on every shipped scene; the CUDA launches are checked on the GPU machine
//! (tests/t2.rs, tests/t3.rs), the block-resident kernel takes the plan
//! as an op array, and the tile kernel's fixed order is held against the
//! plan in tests/cuda_tile.rs.
mod common;
use clothbench::collision::Contacts;
use clothbench::cpu::CpuTechnique;
use clothbench::model::plan::StepOp;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use clothbench::technique::step_from;
use common::*;
use std::sync::Arc;

/// `done` follows `plan`, but for velocity modification's early exit: the
/// passes after one that changed nothing may be left out, and only they.
fn follows(plan: &[StepOp], done: &[StepOp]) -> Result<(), String> {
    if !plan.starts_with(done) {
        let at = plan.iter().zip(done).position(|(a, b)| a != b).unwrap_or(plan.len().min(done.len()));
        return Err(format!("op {at}: the plan has {:?}, the backend did {:?}", plan.get(at), done.get(at)));
    }
    let rest = &plan[done.len()..];
    let last_pass = done.iter().rev().find_map(|op| if let StepOp::LimitClass { pass, .. } = op { Some(*pass) } else { None });
    let later_passes_only = rest.iter().all(|op| match op {
        StepOp::LimitClass { pass, .. } => last_pass.is_some_and(|p| *pass > p),
        StepOp::SeamRejoin => last_pass.is_some(),
        _ => false,
    });
    if later_passes_only {
        Ok(())
    } else {
        Err(format!("the backend stopped before {:?}", rest.first()))
    }
}

#[test]
fn the_cpu_reference_executes_the_plan_on_every_shipped_scene() {
    let names = shipped();
    assert!(names.len() >= 10, "{names:?}");
    for name in &names {
        let model = Model::build(&load(name)).unwrap();
        let method = model.collision.method;
        let plan = model.step_plan(method);
        let mut cpu = CpuTechnique::new(&model, method);
        let control = first_step_control(&model);
        let (mut s, mut next) = (model.initial_state(), model.initial_state());
        for _ in 0..2 {
            step_from(&mut cpu, &model, &s, &mut next, &control, &mut Contacts::default()).unwrap();
            std::mem::swap(&mut s, &mut next);
            follows(&plan.ops, cpu.executed_ops()).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}

/// The check can fail: a plan with two ops swapped is not followed.
#[test]
fn a_sequence_in_another_order_does_not_follow_the_plan() {
    let model = Model::build(&load("tshirt")).unwrap();
    let plan = model.step_plan(CollisionMethod::Exact).ops;
    assert!(follows(&plan, &plan).is_ok());
    let mut swapped = plan.clone();
    swapped.swap(1, 2);
    assert!(follows(&plan, &swapped).is_err());
    assert!(follows(&plan, &plan[..3]).is_err(), "stopping before velocity modification is not an early exit");
}

/// The plan says what a scene needs and in which order: seams held, closed
/// and rejoined after each pass only where there are seams; no collision
/// without a body; every class of every pass.
#[test]
fn the_plan_holds_what_each_scene_needs() {
    let tshirt = Model::build(&load("tshirt")).unwrap();
    let ops = tshirt.step_plan(CollisionMethod::Exact).ops;
    let passes = tshirt.sim.velocity_passes as usize;
    let classes = tshirt.limit_classes() - tshirt.first_limit_class();
    assert_eq!(&ops[..5], &[StepOp::Kick, StepOp::SeamHold, StepOp::Drift, StepOp::SeamClose, StepOp::Collide]);
    assert_eq!(ops.len(), 5 + passes * (classes + 1));
    assert_eq!(ops.iter().filter(|o| **o == StepOp::SeamRejoin).count(), passes);
    let hang = Model::build(&load("hang")).unwrap();
    let ops = hang.step_plan(CollisionMethod::Exact).ops;
    assert!(!ops.contains(&StepOp::Collide) && !ops.contains(&StepOp::SeamHold), "{ops:?}");
    assert_eq!(ops[..2], [StepOp::Kick, StepOp::Drift]);
    // Every op says what it reads and writes.
    for op in &ops {
        assert!(!op.reads().is_empty() && !op.writes().is_empty(), "{op:?}");
    }
}

/// t1's dispatches, per stage (timed steps) and fused or tile-resident
/// (quiet steps), do the plan's ops in its order on every shipped scene it
/// takes (lavapipe in CI).
#[test]
fn t1_dispatches_the_plan_on_every_shipped_scene() {
    let Some(gpu) = t1_gpu() else { return };
    let mut checked = 0;
    for name in shipped() {
        let model = Model::build(&load(&name)).unwrap();
        let plan = model.step_plan(CollisionMethod::Image).ops;
        let mut t1 = clothbench::wgpu_image::WgpuTechnique::new(gpu.clone(), &model, CollisionMethod::Image).unwrap_or_else(|e| panic!("{name}: {e}"));
        for fused in [false, true] {
            assert_eq!(t1.dispatched_ops(fused), plan, "{name}: t1 (fused {fused})");
        }
        if model.all_grid() && model.vertex_count() <= 65_536 {
            let shape = clothbench::gpu::tile::TileShape::tiled("t1-tile", 16, 1);
            if let Ok(mut tiled) =
                clothbench::wgpu_image::WgpuTechnique::named("t1-tile", gpu.clone(), &model, CollisionMethod::Image).and_then(|t| t.with_tile(&model, shape))
            {
                assert_eq!(tiled.dispatched_ops(true), plan, "{name}: t1-tile");
            }
        }
        checked += 1;
    }
    assert!(checked >= 10);
}

fn t1_gpu() -> Option<Arc<clothbench::gpu::GpuContext>> {
    match clothbench::gpu::GpuContext::shared() {
        Ok(g) => Some(g),
        Err(e) => {
            let e = e.for_technique("t1");
            unavailable_or_panic("t1", e);
            None
        }
    }
}

/// The block-resident kernel reads the plan as op codes: kernels/cloth/cloth.cuh's
/// OP_* values are the plan's (StepOp::code), so a kind renumbered on one
/// side only fails here.
#[test]
fn the_block_kernels_op_codes_are_the_plans() {
    let source = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("kernels/cloth/cloth.cuh")).unwrap();
    let defined = |name: &str| -> u32 {
        let line = source.lines().find(|l| l.starts_with(&format!("#define {name} "))).unwrap_or_else(|| panic!("kernels/cloth/cloth.cuh defines no {name}"));
        line.split_whitespace().nth(2).unwrap().trim_end_matches('u').parse().unwrap()
    };
    let kinds =
        [StepOp::Kick, StepOp::SeamHold, StepOp::Drift, StepOp::SeamClose, StepOp::Collide, StepOp::LimitClass { pass: 0, class: 0 }, StepOp::SeamRejoin];
    for op in kinds {
        assert_eq!(defined(op.code_name()), op.code() & 0xff, "{op:?}");
    }
    assert_eq!(StepOp::LimitClass { pass: 3, class: 7 }.code(), 5 | 7 << 8);
    let kernel = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("kernels/cloth/cloth.cu")).unwrap();
    assert!(kernel.contains("const unsigned* __restrict__ ops"), "block_steps takes the plan as an op array");
}

/// The WGSL tile step hard-codes its order as the CUDA one does; its
/// `TILE_OP` marks are its record (src/backends/wgpu_image/tile.rs, `shader_ops`, read from
/// the shader): on every shipped scene that runs tile-resident, with every
/// shape, a step's dispatches perform the step plan's ops, in order, with
/// image maps where the scene has a body. No device needed.
#[test]
fn the_wgsl_tile_step_performs_the_plan_on_every_shipped_scene_it_takes() {
    use clothbench::gpu::tile::{dispatches, grid, TileShape};
    let mut checked = Vec::new();
    for name in shipped() {
        let model = Model::build(&load(&name)).unwrap();
        if grid(&model).is_err() {
            continue;
        }
        let plan = model.step_plan(CollisionMethod::Image);
        let with_maps = model.body.is_present();
        for (tile, per) in [(16, 1), (8, 1), (8, 2), (16, 4), (0, 1000)] {
            let shape = TileShape::tiled("test", tile, per);
            let mut ops = Vec::new();
            for d in dispatches(shape, model.sim.velocity_passes, model.sim.velocity_modification).unwrap() {
                ops.extend(clothbench::wgpu_image::tile::shader_ops(d, plan.limit_classes.clone(), with_maps).unwrap());
            }
            assert_eq!(ops, plan.op_codes(), "{name}, {tile}x{tile} tiles, {per} passes a dispatch: the WGSL tile step's ops against the plan {:?}", plan.ops);
        }
        checked.push(name);
    }
    eprintln!("WGSL tile order checked on {checked:?}");
    assert!(checked.len() >= 3, "only {checked:?} run tile-resident");
}
