//! The CUDA pipeline's tile-resident step (kernels/cloth/tile.cuh; the `t2-tile`
//! ablations): its launches, and one quiet step through them.

use super::*;

/// The tile-resident step's launches (src/backends/gpu/tile.rs's plan) and its scratch.
pub(super) struct DeviceTileStep {
    pub(super) launches: Vec<(crate::gpu::tile::TileDispatch, crate::gpu::tile::TileLaunch)>,
    pub(super) grid: crate::gpu::tile::TileGrid,
    /// Tiles along u and v.
    pub(super) tiles: (u32, u32),
    /// The reported flags the head writes (quiet steps: never read).
    pub(super) reported: U32s,
}

impl<C: DeviceCollision> CudaCloth<C> {
    /// Quiet steps of a plain grid piece run tile-resident in `shape`
    /// (kernels/cloth/tile.cuh; one launch per dispatch of src/backends/gpu/tile.rs's
    /// plan, captured into the batches' graphs); other scenes keep the
    /// per-stage kernels and the device line says why. A region beyond the
    /// device's shared memory makes the shape unavailable.
    pub fn with_tile(mut self, model: &Model, shape: crate::gpu::tile::TileShape) -> Result<Self, TechniqueError> {
        use crate::gpu::tile;
        let grid = match (tile::grid(model), self.collision.as_ref().is_none_or(|c| c.block_maps().is_some())) {
            (Ok(g), true) => g,
            (Err(reason), _) => {
                self.tile = Some(Err(reason));
                return Ok(self);
            }
            (_, false) => {
                self.tile = Some(Err(format!("{} collision is not tile-resident", self.collision.as_ref().map_or("its", |c| c.method().name()))));
                return Ok(self);
            }
        };
        let planned = match tile::dispatches(shape, self.passes, model.sim.velocity_modification) {
            Ok(d) => d,
            Err(reason) => {
                self.tile = Some(Err(reason));
                return Ok(self);
            }
        };
        let tile_side = shape.side(&grid);
        let mut launches = Vec::new();
        for d in planned {
            let bytes = tile::region_bytes(tile_side, d);
            let side = tile_side + 2 * d.halo;
            if bytes > self.kernels.tile_shared_bytes || side * side > crate::cuda::TILE_MAX_CELLS {
                return Err(TechniqueError::Unavailable {
                    technique: shape.name.into(),
                    reason: format!(
                        "a {0}x{0} tile with a {1}-cell halo needs {bytes} B of shared memory ({2} cells); {3} allows {4} B, tile_step {5} cells",
                        shape.tile,
                        d.halo,
                        side * side,
                        self.device_name,
                        self.kernels.tile_shared_bytes,
                        crate::cuda::TILE_MAX_CELLS
                    ),
                });
            }
            launches.push((d, d.launch(tile_side, self.step_plan.limit_classes.clone())));
        }
        let reported = self.stream.alloc_zeros::<u32>(self.params.n as usize).map_err(|e| self.failed(format!("device memory: {e}")))?;
        let tiles = (grid.dims[0].div_ceil(tile_side), grid.dims[1].div_ceil(tile_side));
        self.tile = Some(Ok(DeviceTileStep { launches, grid, tiles, reported }));
        Ok(self)
    }

    /// One quiet step tile-resident: the plan's launches, ping-pong.
    pub(super) fn encode_tile_step(&mut self) -> Result<(), CudaError> {
        let Some(Ok(t)) = &mut self.tile else { return Err(CudaError::Invalid("no tile step".into())) };
        let maps = self.collision.as_ref().and_then(|c| c.block_maps());
        let (mut c, mut d) = (self.cur_x, self.cur_v);
        for (_, launch) in &t.launches {
            let (x0, x1) = self.x.split_at_mut(1);
            let (v0, v1) = self.v.split_at_mut(1);
            let (xi, xo) = if c == 0 { (&x0[0], &mut x1[0]) } else { (&x1[0], &mut x0[0]) };
            let (vi, vo) = if d == 0 { (&v0[0], &mut v1[0]) } else { (&v1[0], &mut v0[0]) };
            let maps = maps.as_ref().map(|m| BlockMaps { params: m.params, maps: m.maps });
            self.kernels.tile_step(
                &self.stream,
                &self.params,
                maps,
                (&self.stand_in.0, &self.stand_in.1),
                (xi, vi),
                (xo, vo),
                &mut t.reported,
                &self.limit_links,
                &t.grid,
                launch,
                t.tiles,
            )?;
            (c, d) = (1 - c, 1 - d);
        }
        (self.cur_x, self.cur_v) = (c, d);
        Ok(())
    }
}
