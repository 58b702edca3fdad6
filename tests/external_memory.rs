//! The Vulkan side of t2's shared hand-off (src/backends/gpu/external.rs) on any
//! Vulkan adapter (lavapipe in CI): a device opened with
//! VK_KHR_external_memory_fd, and an exportable buffer wgpu copies into and
//! out of (released to the external API and acquired back in between),
//! whose memory comes out as a file descriptor. Without an adapter
//! the test says SKIPPED.
mod common;
use clothbench::gpu::external::ExportedBuffer;
use clothbench::gpu::{DeviceNeeds, GpuContext};
use std::sync::Arc;

/// One test at a time on the shared device: run in parallel they hung about
/// once in six runs. Likely (reasoned from wgpu-hal's sources, not traced):
/// `submit_between`'s semaphores attach to the queue's next submission,
/// whichever thread makes it; the other test's submission takes the wait,
/// and its wait for its own work holds wgpu's fence lock while this test's
/// `queue.submit`, which needs it, has not yet let the host signal.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The device opened for the shared hand-off; `None` (the test says
/// SKIPPED) without any GPU adapter. An adapter that cannot open it fails.
fn external_device() -> Option<Arc<GpuContext>> {
    match GpuContext::shared() {
        Err(e @ clothbench::gpu::GpuError::NoAdapter { .. }) => {
            common::skip("no GPU adapter", e);
            return None;
        }
        Err(e) => panic!("{e}"),
        Ok(_) => {}
    }
    Some(GpuContext::shared_for(DeviceNeeds::WgpuExternalMemory).unwrap_or_else(|e| panic!("a Vulkan adapter without the external-memory device: {e}")))
}

#[test]
fn an_exportable_buffer_holds_what_wgpu_copies_into_it_and_exports_a_descriptor() {
    let _alone = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(g) = external_device() else { return };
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
    // Released to the external API and acquired back, as t2-shared does
    // around each copy (raw barriers in encoders of their own).
    use clothbench::gpu::external::Ownership;
    g.queue.submit([exported.ownership_transfer(&g.device, Ownership::Release).unwrap()]);
    let mut enc = g.device.create_command_encoder(&Default::default());
    enc.copy_buffer_to_buffer(&exported.buffer, 0, &staging, 0, size);
    g.queue.submit([exported.ownership_transfer(&g.device, Ownership::Acquire).unwrap(), enc.finish()]);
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

/// The device-side ordering t2-shared uses between wgpu's queue and CUDA's
/// stream, with the host playing CUDA: a copy submitted to wait on one
/// timeline does not run before the host signals it, and signals the other
/// timeline once done. Where the adapter cannot export timelines (lavapipe
/// of Mesa 22), the ordering runs on unexported ones and the test says so.
#[test]
fn a_submission_between_timelines_waits_for_one_and_signals_the_other() {
    use clothbench::gpu::external::{submit_between, ExportedTimeline};
    let _alone = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(g) = external_device() else { return };
    let (consumed, ready) = match (ExportedTimeline::new(&g.device, "consumed"), ExportedTimeline::new(&g.device, "ready")) {
        (Ok(mut a), Ok(mut b)) => {
            let fd = b.take_fd().expect("a descriptor");
            std::fs::File::from(fd).metadata().expect("a live descriptor");
            assert!(b.take_fd().is_none() && a.take_fd().is_some(), "a descriptor is handed out once");
            (a, b)
        }
        (Err(e), _) | (_, Err(e)) => {
            assert!(!common::require_gpu(), "CLOTHBENCH_REQUIRE_GPU=1, but the timelines cannot be exported: {e}");
            eprintln!("NOT TESTED here: the export ({e}); the ordering runs on unexported timelines");
            let mut a = ExportedTimeline::unexported(&g.device, "consumed").unwrap();
            assert!(a.take_fd().is_none(), "an unexported timeline has no descriptor");
            (a, ExportedTimeline::unexported(&g.device, "ready").unwrap())
        }
    };
    let size = 1u64 << 12;
    let usage = wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let src = g.device.create_buffer(&wgpu::BufferDescriptor { label: Some("src"), size, usage, mapped_at_creation: false });
    let dst = g.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("dst"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let data: Vec<u8> = (0..size).map(|i| (i % 253) as u8).collect();
    g.queue.write_buffer(&src, 0, &data);
    for round in 1..=3u64 {
        let mut enc = g.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(&src, 0, &dst, 0, size);
        submit_between(&g.queue, vec![enc.finish()], Some((&consumed, round)), (&ready, round)).unwrap();
        // No poll here: another test's wait on this queue (the device is shared)
        // may hold wgpu's lock until the host signals, as CUDA would on its own.
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert_eq!(ready.value().unwrap(), round - 1, "round {round}: the copy ran before the timeline it waits on was signalled");
        consumed.signal_from_host(round).unwrap();
        g.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        assert_eq!(ready.value().unwrap(), round, "round {round}: the submission did not signal its timeline");
    }
    dst.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    g.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    assert!(dst.slice(..).get_mapped_range().unwrap().iter().eq(data.iter()), "the ordered copy did not copy");
    eprintln!("{}: a copy waited for its timeline 3 times and signalled the other", g.info.name);
}
