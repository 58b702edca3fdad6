//! t1's tile-resident step: its pipelines and the WGSL of each dispatch
//! (the plan is src/backends/gpu/tile.rs's, shared with t2).

pub use crate::gpu::tile::*;

use super::{shaders, Fusion, WgpuTechnique, COMMON};
use crate::model::Model;
use crate::technique::TechniqueError;

/// The tile-resident step's pipelines, one per dispatch of a step.
pub(super) struct TileStep {
    pub(super) shape: TileShape,
    /// Tile side, vertices.
    pub(super) side: u32,
    pub(super) dispatches: Vec<(TileDispatch, wgpu::ComputePipeline)>,
    /// The whole piece's dispatch of `shape.batch` steps, where batch > 1.
    pub(super) batch: Option<wgpu::ComputePipeline>,
    /// Tiles along u and v.
    pub(super) tiles: (u32, u32),
}

impl WgpuTechnique {
    /// Batched steps of a plain grid piece run tile-resident in `shape`
    /// (src/backends/wgpu_image/tile.rs); other scenes keep `IntegrateCollide`'s kernels and
    /// the device line says why. A region beyond this device's workgroup
    /// memory makes the shape unavailable here.
    pub fn with_tile(mut self, model: &Model, shape: TileShape) -> Result<Self, TechniqueError> {
        self.fusion = Fusion::Tile(shape);
        let grid = match grid(model) {
            Ok(g) => g,
            Err(reason) => {
                self.tile = Err(reason);
                return Ok(self);
            }
        };
        let planned = match crate::gpu::tile::dispatches(shape, self.passes, model.sim.velocity_modification) {
            Ok(d) => d,
            Err(reason) => {
                self.tile = Err(reason);
                return Ok(self);
            }
        };
        let unavailable = |reason: String| TechniqueError::Unavailable { technique: shape.name.into(), reason };
        let side = shape.side(&grid);
        if !side.is_multiple_of(2) || side == 0 {
            return Err(unavailable(format!("tile side {side} is not even (the colour classes go by index parity)")));
        }
        let device = &self.gpu.device;
        let limits = device.limits();
        if limits.max_compute_invocations_per_workgroup < THREADS {
            return Err(unavailable(format!(
                "{} runs {} threads a workgroup, the tile step {}",
                self.gpu.info.name, limits.max_compute_invocations_per_workgroup, THREADS
            )));
        }
        let with_maps = self.maps.is_some();
        let shared = [COMMON, shaders::INTEGRATE, if with_maps { shaders::COLLISION_IMAGE } else { "" }].join("\n");
        let layout = &self.pipeline_layouts[with_maps as usize];
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
        let mut dispatches = Vec::new();
        let make = |d: TileDispatch, steps: u32| {
            let src = source(side, steps, d, self.step_plan.limit_classes.clone(), with_maps, &shared);
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("tile step"), source: wgpu::ShaderSource::Wgsl(src.into()) });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("tile step"),
                layout: Some(layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        for d in planned {
            let bytes = region_bytes(side, d);
            if bytes > limits.max_compute_workgroup_storage_size {
                return Err(unavailable(format!(
                    "a {side}x{side} tile with a {}-cell halo needs {bytes} B of workgroup memory; {} has {} B",
                    d.halo, self.gpu.info.name, limits.max_compute_workgroup_storage_size
                )));
            }
            dispatches.push((d, make(d, 1)));
        }
        let batch = (shape.batch > 1).then(|| make(dispatches[0].0, shape.batch));
        let internal = pollster::block_on(internal.pop());
        let validation = pollster::block_on(validation.pop());
        if let Some(e) = internal.or(validation) {
            return Err(unavailable(format!("the tile step's shader does not build on {}: {e}", self.gpu.info.name)));
        }
        let tiles = (grid.dims[0].div_ceil(side), grid.dims[1].div_ceil(side));
        self.tile = Ok(TileStep { shape, side, dispatches, batch, tiles });
        Ok(self)
    }
}

/// The WGSL of one dispatch: its constants and collision hook, then the
/// shared sources and shaders/wgpu_image/tile_step.wgsl.
pub fn source(tile: u32, steps: u32, d: TileDispatch, classes: std::ops::Range<u32>, with_maps: bool, shared: &str) -> String {
    let side = tile + 2 * d.halo;
    let per_thread = (side * side).div_ceil(THREADS);
    let contact = if with_maps { "let c = image_contact(x, v);\n    return TileContact(c.x, c.v, c.reported);" } else { "return TileContact(x, v, false);" };
    format!(
        "const TILE: i32 = {};\nconst HALO: i32 = {};\nconst SIDE: i32 = {side};\nconst PER_THREAD: u32 = {per_thread}u;\n\
         const HEAD: bool = {};\nconst PASSES: u32 = {}u;\nconst FIRST_CLASS: u32 = {}u;\nconst END_CLASS: u32 = {}u;\nconst STEPS: u32 = {steps}u;\n\
         struct TileContact {{\n    x: vec4<f32>,\n    v: vec4<f32>,\n    reported: bool,\n}}\n\
         fn tile_contact(x: vec4<f32>, v: vec4<f32>) -> TileContact {{\n    {contact}\n}}\n{shared}\n{}",
        tile,
        d.halo,
        d.head,
        d.passes,
        classes.start,
        classes.end,
        shaders::TILE_STEP
    )
}

/// The ops one dispatch of shaders/wgpu_image/tile_step.wgsl performs, in order, read
/// from the shader itself: its `// TILE_OP(...)` marks (kernels/cloth/tile.cuh's
/// `TILE_OP`, whose host build logs what it runs), each where the shader
/// does that op, expanded by the construct it stands in: `if (HEAD)`, the
/// passes loop and its colour loop (`where maps`: only with image maps).
/// A test holds the concatenation over a step's dispatches against the
/// step plan, as tests/cuda_tile.rs holds the CUDA kernel's.
pub fn shader_ops(d: TileDispatch, classes: std::ops::Range<u32>, with_maps: bool) -> Result<Vec<u32>, String> {
    shader_ops_of(shaders::TILE_STEP, d, classes, with_maps)
}

/// [`shader_ops`] of the shader text `wgsl`.
fn shader_ops_of(wgsl: &str, d: TileDispatch, classes: std::ops::Range<u32>, with_maps: bool) -> Result<Vec<u32>, String> {
    use crate::model::plan::StepOp;
    let code = |name: &str| {
        [StepOp::Kick, StepOp::SeamHold, StepOp::Drift, StepOp::SeamClose, StepOp::Collide, StepOp::SeamRejoin]
            .into_iter()
            .find(|op| op.code_name() == name)
            .map(|op| op.code())
            .ok_or_else(|| format!("TILE_OP({name}): not an op of the step plan"))
    };
    // Braces opened by each enclosing construct: which one a mark is in.
    #[derive(Clone, Copy, PartialEq)]
    enum Block {
        Head,
        Passes,
        Colours,
        Other,
    }
    let (mut stack, mut ops): (Vec<Block>, Vec<u32>) = (Vec::new(), Vec::new());
    // How many of each construct the shader has: one each.
    let mut seen = [0usize; 3];
    let (mut head_ops, mut class_mark) = (Vec::new(), false);
    for line in wgsl.lines().map(str::trim) {
        if let Some(mark) = line.strip_prefix("// TILE_OP(") {
            let (inner, cond) = mark.split_once(')').ok_or_else(|| format!("unclosed mark: {line}"))?;
            let inside = |b: Block| stack.contains(&b);
            if inner == "OP_LIMIT_CLASS | colour << 8u" {
                if !(inside(Block::Passes) && inside(Block::Colours)) || inside(Block::Head) {
                    return Err(format!("{line}: outside the passes' colour loop"));
                }
                class_mark = true;
            } else {
                if !inside(Block::Head) {
                    return Err(format!("{line}: outside `if (HEAD)`"));
                }
                let only_with_maps = cond.trim() == "where maps";
                if only_with_maps || cond.trim().is_empty() {
                    head_ops.push((code(inner)?, only_with_maps));
                } else {
                    return Err(format!("{line}: unknown condition {cond:?}"));
                }
            }
            continue;
        }
        let line = line.split("//").next().unwrap_or("");
        for ch in line.chars() {
            match ch {
                '{' => {
                    let block = if line.starts_with("if (HEAD)") {
                        Block::Head
                    } else if line.starts_with("for (var p = 0u; p < PASSES") {
                        Block::Passes
                    } else if line.starts_with("for (var colour = FIRST_CLASS; colour < END_CLASS") {
                        Block::Colours
                    } else {
                        Block::Other
                    };
                    if let Some(k) = [Block::Head, Block::Passes, Block::Colours].iter().position(|b| *b == block) {
                        seen[k] += 1;
                    }
                    stack.push(block);
                }
                '}' => {
                    stack.pop();
                }
                _ => {}
            }
        }
    }
    if seen != [1, 1, 1] || !class_mark {
        return Err("expected one `if (HEAD)`, one passes loop and one colour loop in it, with its TILE_OP mark".into());
    }
    if d.head {
        ops.extend(head_ops.iter().filter(|(_, maps)| with_maps || !maps).map(|(c, _)| *c));
    }
    for _ in 0..d.passes {
        ops.extend(classes.clone().map(|class| StepOp::LimitClass { class, pass: 0 }.code()));
    }
    Ok(ops)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: TileDispatch = TileDispatch { head: true, passes: 2, halo: 14, method: crate::scene::VelocityModification::GaussSeidel };

    #[test]
    fn the_shaders_marks_read_as_its_op_order() {
        let ops = shader_ops(HEAD, 1..3, true).unwrap();
        assert_eq!(ops, [0, 2, 4, 5 | 1 << 8, 5 | 2 << 8, 5 | 1 << 8, 5 | 2 << 8]);
        assert_eq!(shader_ops(HEAD, 1..3, false).unwrap(), [0, 2, 5 | 1 << 8, 5 | 2 << 8, 5 | 1 << 8, 5 | 2 << 8]);
        assert_eq!(shader_ops(TileDispatch { head: false, passes: 1, halo: 6, ..HEAD }, 1..2, true).unwrap(), [5 | 1 << 8]);
    }

    #[test]
    fn a_mark_moved_out_of_its_construct_or_reordered_is_seen() {
        let wgsl = shaders::TILE_STEP;
        let swapped = wgsl
            .replace("// TILE_OP(OP_KICK)", "// TILE_OP(OP_TMP)")
            .replace("// TILE_OP(OP_DRIFT)", "// TILE_OP(OP_KICK)")
            .replace("// TILE_OP(OP_TMP)", "// TILE_OP(OP_DRIFT)");
        assert_eq!(shader_ops_of(&swapped, HEAD, 1..2, false).unwrap()[..2], [2, 0], "the record follows the shader's text");
        let outside = wgsl
            .replace("            // TILE_OP(OP_LIMIT_CLASS | colour << 8u)\n", "")
            .replace("    for (var p = 0u; p < PASSES; p++) {", "    // TILE_OP(OP_LIMIT_CLASS | colour << 8u)\n    for (var p = 0u; p < PASSES; p++) {");
        assert!(shader_ops_of(&outside, HEAD, 1..2, false).unwrap_err().contains("outside the passes' colour loop"));
        let unknown = wgsl.replace("// TILE_OP(OP_DRIFT)", "// TILE_OP(OP_DRFT)");
        assert!(shader_ops_of(&unknown, HEAD, 1..2, false).unwrap_err().contains("not an op of the step plan"));
    }
}
