//! Vulkan external memory and semaphores for t2's `shared` hand-off
//! (docs/design/t2-shared-handoff.md): a wgpu device opened with
//! VK_KHR_external_memory_fd (and VK_KHR_external_semaphore_fd where the
//! adapter has it), a buffer whose memory is allocated exportable, wrapped for
//! wgpu and exported as a file descriptor, and timeline semaphores exported
//! the same way, which CUDA imports (src/backends/cuda/mod.rs, `ImportedBuffer`,
//! `ImportedTimeline`). Unsafe code: raw Vulkan (ash) under wgpu-hal, each
//! block with its SAFETY reason.
#![allow(unsafe_code)]

use ash::vk;
use std::os::fd::{FromRawFd, OwnedFd};
use wgpu::hal;
use wgpu::hal::api::Vulkan;

/// The Vulkan side of the hand-off to CUDA failed, by kind: what the
/// adapter or device lacks (a technique needing it is unavailable there)
/// apart from what went wrong (a failure).
#[derive(Debug, Clone, thiserror::Error)]
pub enum ExternalError {
    /// Not a Vulkan adapter, device or queue, or one without an extension,
    /// memory type or exportable handle type the hand-off needs.
    #[error("{0}")]
    Unsupported(String),
    /// A Vulkan call failed.
    #[error("{what}: {result}")]
    Vulkan { what: String, result: vk::Result },
    /// wgpu refused (opening the device from the raw one).
    #[error("{0}")]
    Wgpu(String),
    /// A result that cannot be (a descriptor below 0, no command buffer open).
    #[error("{0}")]
    Invalid(String),
}

/// Opens `adapter` (Vulkan only) as `desc` asks, with the external-memory
/// extension enabled, and the external-semaphore one where the adapter has
/// it (ordering wgpu's queue and CUDA's stream on the device); or why not.
pub fn open_device(adapter: &wgpu::Adapter, desc: &wgpu::DeviceDescriptor<'_>) -> Result<(wgpu::Device, wgpu::Queue), ExternalError> {
    let extension = ash::khr::external_memory_fd::NAME;
    let semaphores = ash::khr::external_semaphore_fd::NAME;
    // SAFETY: the hal adapter is only used within this block, while `adapter` lives.
    let open = unsafe {
        let Some(hal_adapter) = adapter.as_hal::<Vulkan>() else {
            return Err(ExternalError::Unsupported(format!("{} is not a Vulkan adapter ({:?})", adapter.get_info().name, adapter.get_info().backend)));
        };
        let capabilities = hal_adapter.physical_device_capabilities();
        if !capabilities.supports_extension(extension) {
            return Err(ExternalError::Unsupported(format!("{} does not support {}", adapter.get_info().name, extension.to_string_lossy())));
        }
        let with_semaphores = capabilities.supports_extension(semaphores);
        // SAFETY: features and limits are the adapter's own (as request_device would pass them); the
        // callback only adds extensions the device supports (checked above).
        hal_adapter
            .open_with_callback(
                desc.required_features,
                &desc.required_limits,
                &desc.memory_hints,
                Some(Box::new(move |args: hal::vulkan::CreateDeviceCallbackArgs<'_, '_, '_>| {
                    args.extensions.push(extension);
                    if with_semaphores {
                        args.extensions.push(semaphores);
                    }
                })),
            )
            .map_err(|e| ExternalError::Wgpu(format!("opening {} with {}: {e}", adapter.get_info().name, extension.to_string_lossy())))?
    };
    // SAFETY: `open` was opened from this adapter's hal adapter with the descriptor's features and limits.
    unsafe { adapter.create_device_from_hal(open, desc) }.map_err(|e| ExternalError::Wgpu(e.to_string()))
}

/// A wgpu buffer (COPY_DST | COPY_SRC) on memory allocated exportable as an
/// opaque file descriptor (dedicated allocation, device-local).
pub struct ExportedBuffer {
    pub buffer: wgpu::Buffer,
    /// Bytes of its memory allocation (what an importer maps).
    pub allocation_size: u64,
    fd: Option<OwnedFd>,
    /// The Vulkan buffer under `buffer` (for ownership transfers).
    raw: vk::Buffer,
}

impl std::fmt::Debug for ExportedBuffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExportedBuffer").field("size", &self.buffer.size()).field("allocation_size", &self.allocation_size).finish()
    }
}

impl ExportedBuffer {
    /// Allocates `size` bytes on `device` (opened by [`open_device`]).
    pub fn new(device: &wgpu::Device, size: u64, label: &str) -> Result<Self, ExternalError> {
        let fail = |what: &str, e: vk::Result| ExternalError::Vulkan { what: format!("{label}: {what}"), result: e };
        // SAFETY: the raw device, instance and physical device are `device`'s and are used only
        // while it lives; every object made here is destroyed by the drop callback (or on error
        // before it is handed to wgpu), after wgpu has dropped its buffer.
        unsafe {
            let Some(hal_device) = device.as_hal::<Vulkan>() else { return Err(ExternalError::Unsupported(format!("{label}: not a Vulkan device"))) };
            let raw = hal_device.raw_device().clone();
            let instance = hal_device.shared_instance().raw_instance().clone();
            let physical = hal_device.raw_physical_device();
            let handle = vk::ExternalMemoryHandleTypeFlags::OPAQUE_FD;
            let mut external = vk::ExternalMemoryBufferCreateInfo::default().handle_types(handle);
            let info = vk::BufferCreateInfo::default()
                .size(size)
                .usage(vk::BufferUsageFlags::TRANSFER_DST | vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::STORAGE_BUFFER)
                .sharing_mode(vk::SharingMode::EXCLUSIVE)
                .push_next(&mut external);
            let vk_buffer = raw.create_buffer(&info, None).map_err(|e| fail("vkCreateBuffer", e))?;
            let requirements = raw.get_buffer_memory_requirements(vk_buffer);
            let props = instance.get_physical_device_memory_properties(physical);
            let memory_type = (0..props.memory_type_count).find(|&i| {
                requirements.memory_type_bits & (1 << i) != 0 && props.memory_types[i as usize].property_flags.contains(vk::MemoryPropertyFlags::DEVICE_LOCAL)
            });
            let Some(memory_type) = memory_type else {
                raw.destroy_buffer(vk_buffer, None);
                return Err(ExternalError::Unsupported(format!("{label}: no device-local memory type for an exportable buffer")));
            };
            let mut export = vk::ExportMemoryAllocateInfo::default().handle_types(handle);
            let mut dedicated = vk::MemoryDedicatedAllocateInfo::default().buffer(vk_buffer);
            let alloc = vk::MemoryAllocateInfo::default()
                .allocation_size(requirements.size)
                .memory_type_index(memory_type)
                .push_next(&mut export)
                .push_next(&mut dedicated);
            let memory = match raw.allocate_memory(&alloc, None) {
                Ok(m) => m,
                Err(e) => {
                    raw.destroy_buffer(vk_buffer, None);
                    return Err(fail("vkAllocateMemory (exportable)", e));
                }
            };
            let release = {
                let raw = raw.clone();
                move || {
                    raw.destroy_buffer(vk_buffer, None);
                    raw.free_memory(memory, None);
                }
            };
            if let Err(e) = raw.bind_buffer_memory(vk_buffer, memory, 0) {
                release();
                return Err(fail("vkBindBufferMemory", e));
            }
            let fd_device = ash::khr::external_memory_fd::Device::new(&instance, &raw);
            let fd = match fd_device.get_memory_fd(&vk::MemoryGetFdInfoKHR::default().memory(memory).handle_type(handle)) {
                Ok(fd) if fd >= 0 => OwnedFd::from_raw_fd(fd),
                Ok(fd) => {
                    release();
                    return Err(ExternalError::Invalid(format!("{label}: vkGetMemoryFdKHR gave descriptor {fd}")));
                }
                Err(e) => {
                    release();
                    return Err(fail("vkGetMemoryFdKHR", e));
                }
            };
            drop(hal_device);
            let hal_buffer = hal::vulkan::Buffer::from_raw_externally_owned(vk_buffer, Box::new(release));
            let buffer = device.create_buffer_from_hal::<Vulkan>(
                hal_buffer,
                &wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                },
            );
            Ok(Self { buffer, allocation_size: requirements.size, fd: Some(fd), raw: vk_buffer })
        }
    }

    /// The memory's file descriptor, once (the importer takes ownership).
    pub fn take_fd(&mut self) -> Option<OwnedFd> {
        self.fd.take()
    }

    /// A command buffer of one queue-family ownership transfer of the whole
    /// buffer between `device`'s queue family and VK_QUEUE_FAMILY_EXTERNAL
    /// (the buffer is EXCLUSIVE): submitted after the copy that fills it
    /// (`Release`, so the importer's reads see the copy's writes) or before
    /// the next one (`Acquire`, only after a release). In an encoder of its
    /// own: wgpu-core 30 refuses raw and wgpu commands in one encoder.
    pub fn ownership_transfer(&self, device: &wgpu::Device, way: Ownership) -> Result<wgpu::CommandBuffer, ExternalError> {
        // SAFETY: the raw device and queue family are `device`'s, the buffer
        // is this one's (alive while `self` is); the barrier is recorded into
        // the encoder's open command buffer, which wgpu then submits as its own.
        unsafe {
            let Some(hal_device) = device.as_hal::<Vulkan>() else { return Err(ExternalError::Unsupported("not a Vulkan device".into())) };
            let raw = hal_device.raw_device().clone();
            let family = hal_device.queue_family_index();
            drop(hal_device);
            let (src_family, dst_family, src_access, dst_access, src_stage, dst_stage) = match way {
                Ownership::Release => (
                    family,
                    vk::QUEUE_FAMILY_EXTERNAL,
                    vk::AccessFlags::TRANSFER_WRITE,
                    vk::AccessFlags::empty(),
                    vk::PipelineStageFlags::TRANSFER,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                ),
                Ownership::Acquire => (
                    vk::QUEUE_FAMILY_EXTERNAL,
                    family,
                    vk::AccessFlags::empty(),
                    vk::AccessFlags::TRANSFER_WRITE,
                    vk::PipelineStageFlags::TOP_OF_PIPE,
                    vk::PipelineStageFlags::TRANSFER,
                ),
            };
            let barrier = vk::BufferMemoryBarrier::default()
                .src_access_mask(src_access)
                .dst_access_mask(dst_access)
                .src_queue_family_index(src_family)
                .dst_queue_family_index(dst_family)
                .buffer(self.raw)
                .offset(0)
                .size(vk::WHOLE_SIZE);
            let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("exported buffer ownership") });
            let recorded = enc.as_hal_mut::<Vulkan, _, _>(|e| {
                let Some(e) = e else { return false };
                raw.cmd_pipeline_barrier(e.raw_handle(), src_stage, dst_stage, vk::DependencyFlags::empty(), &[], &[barrier], &[]);
                true
            });
            if !recorded {
                return Err(ExternalError::Invalid("the command encoder has no Vulkan command buffer open".into()));
            }
            Ok(enc.finish())
        }
    }
}

/// Which way [`ExportedBuffer::ownership_transfer`] moves the buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ownership {
    /// From this queue's family to the external API.
    Release,
    /// Back from the external API to this queue's family.
    Acquire,
}

/// The Vulkan physical device's UUID (VkPhysicalDeviceIDProperties), what
/// CUDA calls the same card by: memory is shared only within one card.
pub fn device_uuid(device: &wgpu::Device) -> Result<[u8; 16], ExternalError> {
    // SAFETY: the raw instance and physical device are `device`'s, used only
    // while it lives; the properties chain lives on this stack frame.
    unsafe {
        let Some(hal_device) = device.as_hal::<Vulkan>() else { return Err(ExternalError::Unsupported("not a Vulkan device".into())) };
        let instance = hal_device.shared_instance().raw_instance();
        let mut id = vk::PhysicalDeviceIDProperties::default();
        let mut props = vk::PhysicalDeviceProperties2::default().push_next(&mut id);
        instance.get_physical_device_properties2(hal_device.raw_physical_device(), &mut props);
        Ok(id.device_uuid)
    }
}

/// The UUID of the card behind a Vulkan adapter, before any device is
/// opened on it (`None` for another backend).
pub fn adapter_uuid(adapter: &wgpu::Adapter) -> Option<[u8; 16]> {
    // SAFETY: as in `device_uuid`, for the adapter's physical device.
    unsafe {
        let hal_adapter = adapter.as_hal::<Vulkan>()?;
        let instance = hal_adapter.shared_instance().raw_instance();
        let mut id = vk::PhysicalDeviceIDProperties::default();
        let mut props = vk::PhysicalDeviceProperties2::default().push_next(&mut id);
        instance.get_physical_device_properties2(hal_adapter.raw_physical_device(), &mut props);
        Some(id.device_uuid)
    }
}

/// A Vulkan timeline semaphore exportable as an opaque file descriptor: CUDA
/// imports it (src/backends/cuda/mod.rs, `ImportedTimeline`), so wgpu's queue and a
/// CUDA stream wait for each other on the device, not on the host.
pub struct ExportedTimeline {
    semaphore: vk::Semaphore,
    device: ash::Device,
    fd: Option<OwnedFd>,
}

impl std::fmt::Debug for ExportedTimeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExportedTimeline").field("semaphore", &self.semaphore).finish()
    }
}

impl ExportedTimeline {
    /// A timeline at 0 on `device` (opened by [`open_device`]); or why not
    /// (no VK_KHR_external_semaphore_fd, timelines not exportable as opaque fds).
    pub fn new(device: &wgpu::Device, label: &str) -> Result<Self, ExternalError> {
        Self::make(device, label, true)
    }

    /// The same timeline without the export: the ordering on a device that
    /// lacks the extension (lavapipe's tests); it hands out no descriptor.
    pub fn unexported(device: &wgpu::Device, label: &str) -> Result<Self, ExternalError> {
        Self::make(device, label, false)
    }

    fn make(device: &wgpu::Device, label: &str, exported: bool) -> Result<Self, ExternalError> {
        let extension = ash::khr::external_semaphore_fd::NAME;
        // SAFETY: the raw device, instance and physical device are `device`'s, used only while
        // it lives; the semaphore made here is destroyed on error or in Drop, which its owner
        // reaches only once neither queue nor stream has work on it pending.
        unsafe {
            let Some(hal_device) = device.as_hal::<Vulkan>() else { return Err(ExternalError::Unsupported(format!("{label}: not a Vulkan device"))) };
            let raw = hal_device.raw_device().clone();
            if !exported {
                let mut timeline = timeline_at_zero();
                let create = vk::SemaphoreCreateInfo::default().push_next(&mut timeline);
                let semaphore = raw
                    .create_semaphore(&create, None)
                    .map_err(|e| ExternalError::Vulkan { what: format!("{label}: vkCreateSemaphore (timeline)"), result: e })?;
                return Ok(Self { semaphore, device: raw, fd: None });
            }
            if !hal_device.enabled_device_extensions().contains(&extension) {
                return Err(ExternalError::Unsupported(format!(
                    "{label}: the device was opened without {} (the adapter lacks it)",
                    extension.to_string_lossy()
                )));
            }
            let instance = hal_device.shared_instance().raw_instance().clone();
            let handle = vk::ExternalSemaphoreHandleTypeFlags::OPAQUE_FD;
            let mut timeline = timeline_at_zero();
            let mut props = vk::ExternalSemaphoreProperties::default();
            let info = vk::PhysicalDeviceExternalSemaphoreInfo::default().handle_type(handle).push_next(&mut timeline);
            instance.get_physical_device_external_semaphore_properties(hal_device.raw_physical_device(), &info, &mut props);
            if !props.external_semaphore_features.contains(vk::ExternalSemaphoreFeatureFlags::EXPORTABLE) {
                return Err(ExternalError::Unsupported(format!("{label}: timeline semaphores are not exportable as opaque file descriptors here")));
            }
            let mut timeline = timeline_at_zero();
            let mut export = vk::ExportSemaphoreCreateInfo::default().handle_types(handle);
            let create = vk::SemaphoreCreateInfo::default().push_next(&mut timeline).push_next(&mut export);
            let semaphore = raw
                .create_semaphore(&create, None)
                .map_err(|e| ExternalError::Vulkan { what: format!("{label}: vkCreateSemaphore (exportable timeline)"), result: e })?;
            let fd_device = ash::khr::external_semaphore_fd::Device::new(&instance, &raw);
            let fd = match fd_device.get_semaphore_fd(&vk::SemaphoreGetFdInfoKHR::default().semaphore(semaphore).handle_type(handle)) {
                Ok(fd) if fd >= 0 => OwnedFd::from_raw_fd(fd),
                Ok(fd) => {
                    raw.destroy_semaphore(semaphore, None);
                    return Err(ExternalError::Invalid(format!("{label}: vkGetSemaphoreFdKHR gave descriptor {fd}")));
                }
                Err(e) => {
                    raw.destroy_semaphore(semaphore, None);
                    return Err(ExternalError::Vulkan { what: format!("{label}: vkGetSemaphoreFdKHR"), result: e });
                }
            };
            Ok(Self { semaphore, device: raw, fd: Some(fd) })
        }
    }

    /// The semaphore's file descriptor, once (the importer takes ownership).
    pub fn take_fd(&mut self) -> Option<OwnedFd> {
        self.fd.take()
    }

    /// The value the timeline has reached (what the host sees now).
    pub fn value(&self) -> Result<u64, ExternalError> {
        // SAFETY: the semaphore is a live timeline of this device.
        unsafe { self.device.get_semaphore_counter_value(self.semaphore) }
            .map_err(|e| ExternalError::Vulkan { what: "vkGetSemaphoreCounterValue".into(), result: e })
    }

    /// Signals `value` from the host (what the other side does on the device).
    pub fn signal_from_host(&self, value: u64) -> Result<(), ExternalError> {
        // SAFETY: the semaphore is a live timeline of this device; timelines only grow (the caller's values do).
        unsafe { self.device.signal_semaphore(&vk::SemaphoreSignalInfo::default().semaphore(self.semaphore).value(value)) }
            .map_err(|e| ExternalError::Vulkan { what: "vkSignalSemaphore".into(), result: e })
    }
}

/// The create info of a timeline semaphore starting at 0 (for the query and the creation).
fn timeline_at_zero() -> vk::SemaphoreTypeCreateInfo<'static> {
    vk::SemaphoreTypeCreateInfo::default().semaphore_type(vk::SemaphoreType::TIMELINE).initial_value(0)
}

impl Drop for ExportedTimeline {
    fn drop(&mut self) {
        // SAFETY: the owner drops it only after the queue and stream finished with it (see `new`).
        unsafe { self.device.destroy_semaphore(self.semaphore, None) };
    }
}

/// Submits `commands` on `queue`, the GPU starting them only once `wait`
/// has reached its value (if any), and signalling `signal` to its value once
/// they are done: wgpu's queue ordered with another API's work on the device.
///
/// No other thread may submit to `queue` meanwhile: wgpu-hal keeps the
/// semaphores on the queue and attaches them to its next submission,
/// whichever thread makes it (t2-shared submits to its device from the one
/// thread that steps it).
pub fn submit_between(
    queue: &wgpu::Queue,
    commands: Vec<wgpu::CommandBuffer>,
    wait: Option<(&ExportedTimeline, u64)>,
    signal: (&ExportedTimeline, u64),
) -> Result<(), ExternalError> {
    if commands.is_empty() {
        return Err(ExternalError::Invalid("submit_between: no commands (wgpu would make no submission to attach the semaphores to)".into()));
    }
    // SAFETY: the semaphores are live timelines of the device this queue
    // belongs to; wgpu-hal attaches them to its next submission, which is the
    // one made just below (command buffers given: a submission is made).
    unsafe {
        let Some(hal_queue) = queue.as_hal::<Vulkan>() else { return Err(ExternalError::Unsupported("not a Vulkan queue".into())) };
        if let Some((w, value)) = wait {
            hal_queue.add_wait_semaphore(w.semaphore, Some(value), vk::PipelineStageFlags::TRANSFER);
        }
        hal_queue.add_signal_semaphore(signal.0.semaphore, Some(signal.1));
    }
    queue.submit(commands);
    Ok(())
}
