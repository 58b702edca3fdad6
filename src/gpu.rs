//! wgpu device set-up, kept apart from the GPU work so tests can hand in
//! their own device.

use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no wgpu adapter found (looked for backends {backends:?}{hint}); {reason}")]
    NoAdapter { backends: wgpu::Backends, hint: String, reason: String },
    #[error("wgpu device request failed on {adapter}: {reason}")]
    Device { adapter: String, reason: String },
}

/// A device and queue with what the techniques need to know about them.
#[derive(Clone)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub timestamps: bool,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

impl GpuContext {
    /// Finds an adapter (honouring `WGPU_BACKEND`) and opens a device with its
    /// full limits and, where it has them, timestamp queries.
    pub fn new() -> Result<Arc<Self>, GpuError> {
        let backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY | wgpu::Backends::GL);
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            // Trusted code: the full limits of the real adapter are wanted.
            apply_limit_buckets: false,
        }))
        .map_err(|e| GpuError::NoAdapter {
            backends,
            hint: if std::env::var_os("WGPU_BACKEND").is_some() { ", from WGPU_BACKEND".into() } else { String::new() },
            reason: format!("{e}; without a GPU install Mesa's lavapipe (Debian mesa-vulkan-drivers, libvulkan1) and set WGPU_BACKEND=vulkan"),
        })?;
        Self::from_adapter(&adapter)
    }

    pub fn from_adapter(adapter: &wgpu::Adapter) -> Result<Arc<Self>, GpuError> {
        let info = adapter.get_info();
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut features = wgpu::Features::empty();
        if timestamps {
            features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("clothbench"),
            required_features: features,
            required_limits: adapter.limits(),
            experimental_features: Default::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device { adapter: info.name.clone(), reason: e.to_string() })?;
        Ok(Arc::new(Self { device, queue, info, timestamps }))
    }

    pub fn describe(&self) -> String {
        format!("{} ({:?}, driver {} {})", self.info.name, self.info.backend, self.info.driver, self.info.driver_info)
    }
}
