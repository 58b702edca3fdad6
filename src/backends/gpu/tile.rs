//! The tile-resident step's plan, shared by t1 (shaders/wgpu_image/tile_step.wgsl) and
//! t2 (kernels/cloth/tile.cuh): a batched step of a plain grid piece in one
//! dispatch per few velocity-modification passes, each reading and writing
//! x and v once, the springs implicit.
//!
//! A workgroup holds a tile with a halo as wide as what the dispatch's work
//! reaches: the forces reach 2 cells (bend springs), and one Gauss–Seidel
//! velocity-modification pass reaches 6, not 1: its eight colour classes
//! run in order, each moving a vertex from a neighbour's state the classes
//! before it left, so information crosses two cells per direction and pass
//! (measured by [`halo`], which propagates exactly that dependency). A whole
//! step with 4 passes would need a 26-cell halo around every tile (68×68
//! cells, 145 KiB, for a 16×16 tile), beyond workgroup memory; hence
//! [`TileShape::passes_per_dispatch`]. A Jacobi pass (`simulation.
//! velocity_modification = "jacobi"`) reads every spring from the pass's
//! start, so it reaches one cell: a whole step with 16 passes needs an
//! 18-cell halo (52×52 cells, 85 KiB, for a 16×16 tile), and one dispatch
//! (CUDA) runs it; hence [`TileShape::jacobi_passes_per_dispatch`].

use crate::scene::VelocityModification;

use crate::model::{Model, SpringKind};

/// Threads per workgroup or block (shaders/wgpu_image/tile_step.wgsl's `THREADS`, kernels/cloth/tile.cuh's TILE_THREADS).
pub const THREADS: u32 = 256;
/// Bytes of workgroup memory per region cell: x and v as vec4<f32>.
const CELL_BYTES: u32 = 32;

/// How a tile-resident step is cut: the tile's side and how many
/// velocity-modification passes each dispatch runs (the halo follows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileShape {
    /// Technique name of this shape (registry).
    pub name: &'static str,
    /// Tile side, vertices (even: the colour classes go by index parity);
    /// 0: the whole piece in one tile, halo 0 (small cloths).
    pub tile: u32,
    /// Gauss–Seidel velocity-modification passes per dispatch (at least 1);
    /// the first dispatch also runs forces, integration and collision.
    pub passes_per_dispatch: u32,
    /// Jacobi passes per dispatch (at least 1; 0: the shape runs none and
    /// refuses a Jacobi scene).
    pub jacobi_passes_per_dispatch: u32,
    /// Whole steps per dispatch, the state in workgroup memory between
    /// them (only for the whole piece in one tile; 1 otherwise).
    pub batch: u32,
}

impl TileShape {
    /// A tiled shape: `tile` sides, `passes_per_dispatch` passes a dispatch.
    pub const fn tiled(name: &'static str, tile: u32, passes_per_dispatch: u32) -> Self {
        Self { name, tile, passes_per_dispatch, jacobi_passes_per_dispatch: 0, batch: 1 }
    }

    /// This shape running `passes` Jacobi passes a dispatch.
    pub const fn with_jacobi(self, passes: u32) -> Self {
        Self { jacobi_passes_per_dispatch: passes, ..self }
    }

    /// The whole piece in one workgroup, `batch` steps a dispatch.
    pub const fn whole(name: &'static str, batch: u32) -> Self {
        Self { name, tile: 0, passes_per_dispatch: u32::MAX, jacobi_passes_per_dispatch: 0, batch }
    }

    /// The tile side on `grid`, vertices: the piece's longer side (rounded
    /// up to even) for the whole piece.
    pub fn side(&self, grid: &TileGrid) -> u32 {
        if self.tile == 0 {
            grid.dims[0].max(grid.dims[1]).next_multiple_of(2)
        } else {
            self.tile
        }
    }
}

/// The grid a tile-resident step needs, as shaders/wgpu_image/tile_step.wgsl's and
/// kernels/cloth/tile.cuh's `TileGrid`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TileGrid {
    pub dims: [u32; 4],
    pub rest: [f32; 4],
    pub k: [f32; 4],
    pub material: [f32; 4],
}

/// The colour classes' partner offsets as src/model.rs builds them (class
/// 1..=8): the other end of grid vertex (u, v)'s spring of the class.
fn partner(class: usize, u: i32, v: i32) -> (i32, i32) {
    let even = |a: i32| a.rem_euclid(2) == 0;
    match class {
        1 if even(u) => (u + 1, v),
        1 => (u - 1, v),
        2 if !even(u) => (u + 1, v),
        2 => (u - 1, v),
        3 if even(v) => (u, v + 1),
        3 => (u, v - 1),
        4 if !even(v) => (u, v + 1),
        4 => (u, v - 1),
        5 if even(u) => (u + 1, v + 1),
        5 => (u - 1, v - 1),
        6 if !even(u) => (u + 1, v + 1),
        6 => (u - 1, v - 1),
        7 if even(u) => (u + 1, v - 1),
        7 => (u - 1, v + 1),
        8 if !even(u) => (u + 1, v - 1),
        _ => (u - 1, v + 1),
    }
}

/// The halo a dispatch needs around a `tile`-sided tile at an even origin:
/// the smallest width for which every tile cell's result depends only on
/// cells inside the region, propagating the dependency exactly: the forces
/// need every neighbour within 2 cells, each colour class of each
/// Gauss–Seidel pass the cell and its partner (from what the classes before
/// left), each Jacobi pass the cell and its partners in every class (from
/// the pass's start).
pub fn halo(tile: u32, head: bool, passes: u32, method: VelocityModification) -> u32 {
    let reach = if head { 2 } else { 0 };
    (0..64u32)
        .find(|&h| {
            let side = (tile + 2 * h) as i32;
            let lo = -(h as i32);
            let inside = |a: i32, b: i32, r: i32| a >= lo + r && b >= lo + r && a < lo + side - r && b < lo + side - r;
            let mut valid: std::collections::HashSet<(i32, i32)> =
                (lo..lo + side).flat_map(|a| (lo..lo + side).map(move |b| (a, b))).filter(|&(a, b)| inside(a, b, reach)).collect();
            for _ in 0..passes {
                match method {
                    VelocityModification::GaussSeidel => {
                        for class in 1..=8 {
                            valid = valid.iter().copied().filter(|&(a, b)| valid.contains(&partner(class, a, b))).collect();
                        }
                    }
                    VelocityModification::Jacobi | VelocityModification::JacobiChebyshev => {
                        valid = valid.iter().copied().filter(|&(a, b)| (1..=8).all(|class| valid.contains(&partner(class, a, b)))).collect();
                    }
                }
            }
            (0..tile as i32).all(|a| (0..tile as i32).all(|b| valid.contains(&(a, b))))
        })
        .expect("a halo under 64 cells")
}

/// The model's one grid piece as the tile step reads it, or why its step
/// cannot be tile-resident (seams, several pieces, springs unlike a plain grid's).
pub fn grid(model: &Model) -> Result<TileGrid, String> {
    let [piece] = model.pieces.as_slice() else {
        return Err(format!("{} cloth pieces (the tile step runs one grid piece)", model.pieces.len()));
    };
    if !piece.is_grid() {
        return Err(format!("piece `{}` is a pattern piece, not a plain grid (the tile step runs a grid)", piece.name));
    }
    if !model.seams.is_empty() {
        return Err("seams (their kernels run between integration and collision)".into());
    }
    if model.sim.sewing_damping > 0.0 {
        return Err("simulation.sewing_damping (the tile kernels take one damping per vertex)".into());
    }
    let uniform = |values: &[f64], what: &str| -> Result<f32, String> {
        let first = values.first().copied().unwrap_or(0.0) as f32;
        match values.iter().find(|v| **v as f32 != first) {
            Some(other) => Err(format!("{what} differs between vertices ({first} and {other})")),
            None => Ok(first),
        }
    };
    let mass = uniform(&model.mass, "the vertex mass")?;
    let damping = uniform(&model.damping, "the damping")?;
    // Every spring's rest length and stiffness as its kind's first (in f32,
    // the precision the kernels run at, within a few units in the last place).
    let mut rest = [None::<f32>; 3];
    let mut k = [0f32; 3];
    for s in &model.springs {
        let kind = match s.kind {
            SpringKind::Stretch => 0,
            SpringKind::Shear => 1,
            SpringKind::Bend => 2,
        };
        let r = *rest[kind].get_or_insert(s.rest as f32);
        k[kind] = s.k as f32;
        if ((s.rest as f32 - r) / r).abs() > 4.0 * f32::EPSILON || s.k as f32 != k[kind] {
            return Err(format!("its {:?} springs differ in rest length or stiffness (a plain grid's do not)", s.kind));
        }
    }
    // A kind without springs (zero stiffness) adds no force and limits nothing.
    let limited = |kind: usize| if rest[kind].is_some() { 1.0 } else { 0.0 };
    Ok(TileGrid {
        dims: [piece.m, piece.n, piece.first, 0],
        rest: [rest[0].unwrap_or(0.0), rest[1].unwrap_or(0.0), rest[2].unwrap_or(0.0), 0.0],
        k: [k[0], k[1], k[2], 0.0],
        material: [mass, damping, limited(0), limited(1)],
    })
}

/// One dispatch of the step: whether it is the head (forces to collision),
/// its passes, its halo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileDispatch {
    pub head: bool,
    pub passes: u32,
    pub halo: u32,
    pub method: VelocityModification,
}

/// A dispatch as kernels/cloth/tile.cuh's `TileDispatch` takes it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TileLaunch {
    pub tile: i32,
    pub halo: i32,
    pub head: u32,
    pub passes: u32,
    /// The velocity-modification classes of a pass, [first_class,
    /// end_class) (StepPlan::limit_classes).
    pub first_class: u32,
    pub end_class: u32,
    /// 1: the passes are Jacobi passes.
    pub jacobi: u32,
}

impl TileDispatch {
    /// Its launch for tiles of side `side` (TileShape::side).
    pub fn launch(&self, side: u32, classes: std::ops::Range<u32>) -> TileLaunch {
        TileLaunch {
            tile: side as i32,
            halo: self.halo as i32,
            head: self.head as u32,
            passes: self.passes,
            first_class: classes.start,
            end_class: classes.end,
            jacobi: (self.method == VelocityModification::Jacobi) as u32,
        }
    }
}

/// The dispatches of one step with `passes` velocity-modification passes
/// of `method`, or why the shape runs none of that method.
pub fn dispatches(shape: TileShape, passes: u32, method: VelocityModification) -> Result<Vec<TileDispatch>, String> {
    let per = match method {
        VelocityModification::GaussSeidel => shape.passes_per_dispatch.max(1),
        VelocityModification::Jacobi if shape.jacobi_passes_per_dispatch == 0 => {
            return Err(format!("simulation.velocity_modification = \"jacobi\" (`{}` sweeps colour classes)", shape.name));
        }
        VelocityModification::Jacobi => shape.jacobi_passes_per_dispatch,
        VelocityModification::JacobiChebyshev => return Err("simulation.velocity_modification = \"jacobi_chebyshev\" (the cpu reference only)".into()),
    };
    if shape.tile == 0 {
        // The whole piece: nothing outside it to reach.
        return Ok(vec![TileDispatch { head: true, passes, halo: 0, method }]);
    }
    let head_passes = passes.min(per);
    let mut out = vec![TileDispatch { head: true, passes: head_passes, halo: halo(shape.tile, true, head_passes, method), method }];
    let mut left = passes - head_passes;
    while left > 0 {
        let p = left.min(per);
        out.push(TileDispatch { head: false, passes: p, halo: halo(shape.tile, false, p, method), method });
        left -= p;
    }
    Ok(out)
}

/// Workgroup (shared) memory a dispatch's region takes around tiles of
/// side `side`, bytes.
pub fn region_bytes(side: u32, d: TileDispatch) -> u32 {
    let side = side + 2 * d.halo;
    side * side * CELL_BYTES
}

/// Bytes a tile-resident step moves per vertex to and from device memory:
/// x and v read and written once per dispatch (the halo's reads counted as
/// cache hits; once per batch for the whole piece), the maps' texels and the
/// reported flag, a tether link and its pin per pass where the cloth has pins;
/// None where the shape runs none of the model's passes.
pub fn bytes_per_vertex_step(model: &Model, shape: TileShape) -> Option<f64> {
    let passes = model.sim.velocity_passes;
    let dispatches = dispatches(shape, passes, model.sim.velocity_modification).ok()?.len() as f64 / shape.batch.max(1) as f64;
    let maps = if model.body.is_present() { 3.0 * 4.0 + 4.0 } else { 0.0 };
    let tethers = if model.limit_colour_offsets[1] > 0 { passes as f64 * 8.0 } else { 0.0 };
    Some(dispatches * 64.0 + maps + tethers)
}

#[cfg(test)]
mod tests {
    use super::*;
    const GS: VelocityModification = VelocityModification::GaussSeidel;
    const JACOBI: VelocityModification = VelocityModification::Jacobi;

    /// The halo is the dependency's reach: 2 for the forces, 6 per pass, for
    /// any even tile; one cell less leaves a tile cell depending on the outside.
    #[test]
    fn the_halo_covers_forces_and_six_cells_per_velocity_modification_pass() {
        for tile in [8, 16] {
            for passes in 0..4 {
                assert_eq!(halo(tile, true, passes, GS), 2 + 6 * passes, "tile {tile}, {passes} passes");
                assert_eq!(halo(tile, false, passes, GS), 6 * passes, "tile {tile}, {passes} passes");
            }
        }
    }

    /// A Jacobi pass reads its partners from the pass's start: it reaches one
    /// cell, so 16 passes and the forces fit an 18-cell halo.
    #[test]
    fn the_halo_covers_forces_and_one_cell_per_jacobi_pass() {
        for tile in [8, 16] {
            for passes in [0, 1, 4, 16] {
                assert_eq!(halo(tile, true, passes, JACOBI), 2 + passes, "tile {tile}, {passes} passes");
                assert_eq!(halo(tile, false, passes, JACOBI), passes, "tile {tile}, {passes} passes");
            }
        }
    }

    /// All of a step's Jacobi passes go in the shape's dispatches of
    /// `jacobi_passes_per_dispatch`; a shape without Jacobi passes says so.
    #[test]
    fn a_shape_runs_jacobi_passes_only_where_it_declares_them() {
        let gs_only = TileShape::tiled("gs", 16, 4);
        assert!(dispatches(gs_only, 8, JACOBI).unwrap_err().contains("`gs` sweeps colour classes"));
        assert!(dispatches(TileShape::whole("w", 64), 8, JACOBI).is_err());
        let d = dispatches(gs_only.with_jacobi(16), 8, JACOBI).unwrap();
        assert_eq!(d, [TileDispatch { head: true, passes: 8, halo: 10, method: JACOBI }]);
        let d = dispatches(gs_only.with_jacobi(16), 20, JACOBI).unwrap();
        assert_eq!(d.iter().map(|d| (d.head, d.passes, d.halo)).collect::<Vec<_>>(), [(true, 16, 18), (false, 4, 4)]);
        assert_eq!(d[0].launch(16, 0..9).jacobi, 1);
        assert_eq!(dispatches(gs_only.with_jacobi(16), 4, GS).unwrap()[0].launch(16, 0..9).jacobi, 0);
    }

    /// The halo's model of the colour classes is the model's own: every
    /// limited spring of class c joins partners by [`partner`], both ways.
    #[test]
    fn the_halo_s_colour_classes_are_the_model_s() {
        let scene = crate::scene::LoadedScene::load(&crate::scene::resolve("hang")).unwrap();
        let model = Model::build(&scene).unwrap();
        let piece = &model.pieces[0];
        let uv = |i: u32| (((i - piece.first) % piece.m) as i32, ((i - piece.first) / piece.m) as i32);
        let mut checked = 0;
        for class in 1..crate::model::LIMIT_COLOURS {
            let range = model.limit_colour_offsets[class] as usize..model.limit_colour_offsets[class + 1] as usize;
            for &(i, j, _) in &model.limited_springs[range] {
                let (a, b) = (uv(i), uv(j));
                assert_eq!(partner(class, a.0, a.1), b, "class {class}: {a:?} -> {b:?}");
                assert_eq!(partner(class, b.0, b.1), a, "class {class}: {b:?} -> {a:?}");
                checked += 1;
            }
        }
        assert!(checked > 1000, "{checked} springs");
    }

    #[test]
    fn a_step_is_cut_into_dispatches_of_at_most_the_shape_s_passes() {
        let shape = TileShape::tiled("t", 16, 2);
        let d = dispatches(shape, 5, GS).unwrap();
        assert_eq!(d.iter().map(|d| (d.head, d.passes)).collect::<Vec<_>>(), [(true, 2), (false, 2), (false, 1)]);
        assert_eq!(dispatches(shape, 0, GS).unwrap().iter().map(|d| (d.head, d.passes, d.halo)).collect::<Vec<_>>(), [(true, 0, 2)]);
        assert_eq!(region_bytes(16, d[0]), (16 + 2 * 14) * (16 + 2 * 14) * 32);
        let whole = TileShape::whole("w", 64);
        assert_eq!(dispatches(whole, 6, GS).unwrap(), [TileDispatch { head: true, passes: 6, halo: 0, method: GS }]);
        let grid = TileGrid { dims: [31, 24, 0, 0], rest: [0.0; 4], k: [0.0; 4], material: [0.0; 4] };
        assert_eq!((whole.side(&grid), shape.side(&grid)), (32, 16));
    }
}
