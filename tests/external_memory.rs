//! The Vulkan side of t2's shared hand-off (src/gpu/external.rs) on any
//! Vulkan adapter (lavapipe in CI): a device opened with
//! VK_KHR_external_memory_fd, and an exportable buffer wgpu copies into and
//! out of, whose memory comes out as a file descriptor. Without an adapter
//! the test says SKIPPED.
use clothbench::gpu::external::ExportedBuffer;
use clothbench::gpu::{DeviceNeeds, GpuContext};

#[test]
fn an_exportable_buffer_holds_what_wgpu_copies_into_it_and_exports_a_descriptor() {
    if let Err(e) = GpuContext::shared() {
        eprintln!("SKIPPED (no GPU adapter): {e}");
        return;
    }
    let g = GpuContext::shared_for(DeviceNeeds::WgpuExternalMemory).unwrap_or_else(|e| panic!("a Vulkan adapter without the external-memory device: {e}"));
    assert_eq!(g.opened_for, DeviceNeeds::WgpuExternalMemory);
    let size = 1u64 << 16;
    let mut exported = ExportedBuffer::new(&g.device, size, "test maps").unwrap();
    assert!(exported.allocation_size >= size);
    let data: Vec<u8> = (0..size).map(|i| (i * 7 % 251) as u8).collect();
    g.queue.write_buffer(&exported.buffer, 0, &data);
    // Out again through a mappable buffer: wgpu uses the raw buffer as its own.
    let staging = g.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = g.device.create_command_encoder(&Default::default());
    enc.copy_buffer_to_buffer(&exported.buffer, 0, &staging, 0, size);
    g.queue.submit([enc.finish()]);
    staging.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    g.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    assert!(staging.slice(..).get_mapped_range().unwrap().iter().eq(data.iter()), "the exported buffer did not hold what was written");
    let fd = exported.take_fd().expect("a descriptor");
    assert!(exported.take_fd().is_none(), "the descriptor is handed out once");
    let file = std::fs::File::from(fd);
    let meta = file.metadata().expect("a live descriptor");
    eprintln!("exported {size} B on {}: allocation {} B, descriptor of {} B", g.info.name, exported.allocation_size, meta.len());
    // The card's UUID, which t2-shared compares with CUDA's.
    let uuid = clothbench::gpu::external::device_uuid(&g.device).unwrap();
    assert_eq!(uuid, clothbench::gpu::external::device_uuid(&g.device).unwrap());
    assert!(uuid.iter().any(|b| *b != 0), "an all-zero device UUID");
    // Dropped here: wgpu drops its buffer, then the drop callback frees the memory.
    drop(exported);
    g.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
}
