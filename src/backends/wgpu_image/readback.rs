//! t1's readbacks: the one mappable buffer every readback reuses, the copy
//! of state buffers (and timestamps) into it, and the maps.

use super::*;

impl WgpuTechnique {
    /// The readback buffer, at least `size` bytes: made once, not per readback.
    pub(super) fn staging(&self, size: u64) -> wgpu::Buffer {
        let mut slot = self.staging.borrow_mut();
        if slot.as_ref().is_none_or(|b| b.size() < size) {
            *slot = Some(self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: size.max(16),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        slot.clone().unwrap()
    }

    /// Copies buffers back and waits (the only round trip).
    pub(super) fn read_back(&self, buffers: &[(&wgpu::Buffer, u64)], timestamps: bool) -> Result<(Vec<Vec<u8>>, Option<Vec<u64>>), TechniqueError> {
        let device = &self.gpu.device;
        let ts_bytes = if timestamps && self.queries.is_some() { 16 * STAGES.len() as u64 } else { 0 };
        let total: u64 = buffers.iter().map(|b| b.1).sum::<u64>() + ts_bytes;
        let staging = self.staging(total);
        let mut enc = device.create_command_encoder(&Default::default());
        let mut off = 0;
        for (b, size) in buffers {
            enc.copy_buffer_to_buffer(b, 0, &staging, off, *size);
            off += size;
        }
        if ts_bytes > 0 {
            let (set, buf) = self.queries.as_ref().unwrap();
            enc.resolve_query_set(set, 0..2 * STAGES.len() as u32, buf, 0);
            enc.copy_buffer_to_buffer(buf, 0, &staging, off, ts_bytes);
        }
        self.gpu.queue.submit([enc.finish()]);
        let slice = staging.slice(..total.max(16));
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(failed(self.name))?;
        let data = slice.get_mapped_range().map_err(failed(self.name))?;
        let mut out = Vec::new();
        let mut o = 0usize;
        for (_, size) in buffers {
            out.push(data[o..o + *size as usize].to_vec());
            o += *size as usize;
        }
        let stamps = (ts_bytes > 0).then(|| bytemuck::cast_slice::<u8, u64>(&data[o..o + ts_bytes as usize]).to_vec());
        drop(data);
        staging.unmap();
        Ok((out, stamps))
    }

    pub(super) fn read_maps(&mut self) -> Result<Option<DepthNormalMaps>, TechniqueError> {
        let (gpu, name) = (self.gpu.clone(), self.name);
        let Some(m) = &mut self.maps else { return Ok(None) };
        m.renderer.read(&gpu).map(Some).map_err(failed(name))
    }
}
