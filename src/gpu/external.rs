//! Vulkan external memory for t2's `shared` hand-off (docs/design/t2-shared-handoff.md):
//! a wgpu device opened with VK_KHR_external_memory_fd, and a buffer whose
//! memory is allocated exportable, wrapped for wgpu and exported as a file
//! descriptor that CUDA imports (src/cuda/mod.rs, `ImportedMaps`). Unsafe
//! code: raw Vulkan (ash) under wgpu-hal, each block with its SAFETY reason.
#![allow(unsafe_code)]

use ash::vk;
use std::os::fd::{FromRawFd, OwnedFd};
use wgpu::hal;
use wgpu::hal::api::Vulkan;

/// Opens `adapter` (Vulkan only) as `desc` asks, with the external-memory
/// extension enabled; or why not.
pub fn open_device(adapter: &wgpu::Adapter, desc: &wgpu::DeviceDescriptor<'_>) -> Result<(wgpu::Device, wgpu::Queue), String> {
    let extension = ash::khr::external_memory_fd::NAME;
    // SAFETY: the hal adapter is only used within this block, while `adapter` lives.
    let open = unsafe {
        let Some(hal_adapter) = adapter.as_hal::<Vulkan>() else {
            return Err(format!("{} is not a Vulkan adapter ({:?})", adapter.get_info().name, adapter.get_info().backend));
        };
        if !hal_adapter.physical_device_capabilities().supports_extension(extension) {
            return Err(format!("{} does not support {}", adapter.get_info().name, extension.to_string_lossy()));
        }
        // SAFETY: features and limits are the adapter's own (as request_device would pass them); the
        // callback only adds an extension the device supports (checked above).
        hal_adapter
            .open_with_callback(
                desc.required_features,
                &desc.required_limits,
                &desc.memory_hints,
                Some(Box::new(move |args: hal::vulkan::CreateDeviceCallbackArgs<'_, '_, '_>| args.extensions.push(extension))),
            )
            .map_err(|e| format!("opening {} with {}: {e}", adapter.get_info().name, extension.to_string_lossy()))?
    };
    // SAFETY: `open` was opened from this adapter's hal adapter with the descriptor's features and limits.
    unsafe { adapter.create_device_from_hal(open, desc) }.map_err(|e| e.to_string())
}

/// A wgpu buffer (COPY_DST | COPY_SRC) on memory allocated exportable as an
/// opaque file descriptor (dedicated allocation, device-local).
pub struct ExportedBuffer {
    pub buffer: wgpu::Buffer,
    /// Bytes of its memory allocation (what an importer maps).
    pub allocation_size: u64,
    fd: Option<OwnedFd>,
}

impl std::fmt::Debug for ExportedBuffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExportedBuffer").field("size", &self.buffer.size()).field("allocation_size", &self.allocation_size).finish()
    }
}

impl ExportedBuffer {
    /// Allocates `size` bytes on `device` (opened by [`open_device`]).
    pub fn new(device: &wgpu::Device, size: u64, label: &str) -> Result<Self, String> {
        let fail = |what: &str, e: vk::Result| format!("{label}: {what}: {e}");
        // SAFETY: the raw device, instance and physical device are `device`'s and are used only
        // while it lives; every object made here is destroyed by the drop callback (or on error
        // before it is handed to wgpu), after wgpu has dropped its buffer.
        unsafe {
            let Some(hal_device) = device.as_hal::<Vulkan>() else { return Err(format!("{label}: not a Vulkan device")) };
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
                return Err(format!("{label}: no device-local memory type for an exportable buffer"));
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
                    return Err(format!("{label}: vkGetMemoryFdKHR gave descriptor {fd}"));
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
            Ok(Self { buffer, allocation_size: requirements.size, fd: Some(fd) })
        }
    }

    /// The memory's file descriptor, once (the importer takes ownership).
    pub fn take_fd(&mut self) -> Option<OwnedFd> {
        self.fd.take()
    }
}

/// The Vulkan physical device's UUID (VkPhysicalDeviceIDProperties), what
/// CUDA calls the same card by: memory is shared only within one card.
pub fn device_uuid(device: &wgpu::Device) -> Result<[u8; 16], String> {
    // SAFETY: the raw instance and physical device are `device`'s, used only
    // while it lives; the properties chain lives on this stack frame.
    unsafe {
        let Some(hal_device) = device.as_hal::<Vulkan>() else { return Err("not a Vulkan device".into()) };
        let instance = hal_device.shared_instance().raw_instance();
        let mut id = vk::PhysicalDeviceIDProperties::default();
        let mut props = vk::PhysicalDeviceProperties2::default().push_next(&mut id);
        instance.get_physical_device_properties2(hal_device.raw_physical_device(), &mut props);
        Ok(id.device_uuid)
    }
}
