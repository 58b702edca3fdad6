//! wgpu device set-up, kept apart from the GPU work so tests can hand in
//! their own device.

pub mod card;
pub mod external;
pub mod layout;
pub mod maps;
pub mod shaders;
pub mod skin;
pub mod tile;

use std::sync::Arc;

#[derive(Debug, Clone, thiserror::Error)]
pub enum GpuError {
    #[error("no wgpu adapter found (looked for backends {backends:?}{hint}); {reason}")]
    NoAdapter { backends: wgpu::Backends, hint: String, reason: String },
    /// An adapter is there but would not give a device (NVIDIA's headless
    /// GL: "Parent device is lost"): nothing can run on it.
    #[error("the wgpu adapter {adapter} is there but could not give a device (device request failed: {reason})")]
    NoDevice { adapter: String, reason: String },
    /// A device that was opened failed at its work.
    #[error("wgpu device error on {adapter}: {reason}")]
    Device { adapter: String, reason: String },
    #[error("{needs:?} is not a wgpu device")]
    NotWgpu { needs: DeviceNeeds },
    #[error("no {what}: {reason}")]
    Missing { what: String, reason: String },
}

impl GpuError {
    /// As a technique's error: no adapter, one without what the technique
    /// needs, or one that gives no device makes it unavailable (tests skip,
    /// or fail under CLOTHBENCH_REQUIRE_GPU); a device that fails at its
    /// work is a failure (tests fail).
    pub fn for_technique(self, technique: &str) -> crate::technique::TechniqueError {
        use crate::technique::TechniqueError;
        match self {
            GpuError::NoAdapter { .. } | GpuError::NoDevice { .. } | GpuError::NotWgpu { .. } | GpuError::Missing { .. } => {
                TechniqueError::Unavailable { technique: technique.into(), reason: self.to_string() }
            }
            GpuError::Device { .. } => TechniqueError::Failed { technique: technique.into(), message: self.to_string() },
        }
    }
}

/// The device a technique opens: its set-up depends on what it needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceNeeds {
    /// None: the host.
    Host,
    /// A wgpu device (compute and rendering; timestamps where the adapter has them).
    Wgpu,
    /// A wgpu device on Vulkan opened with the external-memory extensions,
    /// so buffers it renders into can be shared with CUDA (t2's zero-copy
    /// hand-off), and a CUDA context on the same card.
    WgpuExternalMemory,
    /// A CUDA context only.
    Cuda,
}

/// A device and queue with what the techniques need to know about them.
#[derive(Clone)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub timestamps: bool,
    /// What it was opened for: a technique that needs more must not be handed it.
    pub opened_for: DeviceNeeds,
    /// The card, where it was chosen as one (`--gpu`, or the CUDA device's).
    pub card: Option<card::CardInUse>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

/// Devices opened by this process (`from_adapter` calls that succeeded).
static DEVICES_OPENED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// How many wgpu devices this process has opened.
pub fn devices_opened() -> usize {
    DEVICES_OPENED.load(std::sync::atomic::Ordering::Relaxed)
}

impl GpuContext {
    /// The process's one device, opened on first use (`new`), or the error
    /// that first attempt gave. Every technique a process makes shares it:
    /// NVIDIA's Vulkan driver refused a 31st instance in one process (an
    /// accuracy run makes 54 t1 configurations), and opening a device costs
    /// more than many a short run.
    pub fn shared() -> Result<Arc<Self>, GpuError> {
        Self::shared_for(DeviceNeeds::Wgpu)
    }

    /// The process's one device opened for `needs`, one cached per kind of
    /// set-up: a technique needing external memory never gets the plain device.
    pub fn shared_for(needs: DeviceNeeds) -> Result<Arc<Self>, GpuError> {
        static PLAIN: std::sync::OnceLock<Result<Arc<GpuContext>, GpuError>> = std::sync::OnceLock::new();
        static EXTERNAL: std::sync::OnceLock<Result<Arc<GpuContext>, GpuError>> = std::sync::OnceLock::new();
        match needs {
            DeviceNeeds::Wgpu => PLAIN.get_or_init(Self::new).clone(),
            DeviceNeeds::WgpuExternalMemory => EXTERNAL.get_or_init(Self::new_with_external_memory).clone(),
            DeviceNeeds::Host | DeviceNeeds::Cuda => Err(GpuError::NotWgpu { needs }),
        }
    }

    /// A Vulkan device with the external-memory extension t2's shared
    /// hand-off needs (src/backends/gpu/external.rs); an adapter that is not Vulkan or
    /// lacks the extension is an error naming it.
    fn new_with_external_memory() -> Result<Arc<Self>, GpuError> {
        let (adapter, card) = Self::adapter()?;
        Self::open(&adapter, DeviceNeeds::WgpuExternalMemory, card)
    }

    /// Finds an adapter (honouring `WGPU_BACKEND`) and opens a device with its
    /// full limits and, where it has them, timestamp queries.
    pub fn new() -> Result<Arc<Self>, GpuError> {
        let (adapter, card) = Self::adapter()?;
        Self::open(&adapter, DeviceNeeds::Wgpu, card)
    }

    /// The adapter to open (honouring `WGPU_BACKEND`): the CUDA device's card
    /// where there is a CUDA driver (`--gpu N` is CUDA's N-th), else the
    /// N-th card in PCI order, else (nothing asked, no CUDA) wgpu's choice.
    fn adapter() -> Result<(wgpu::Adapter, Option<card::CardInUse>), GpuError> {
        let backends = backends();
        let instance = instance(backends);
        let requested = card::requested();
        let cuda = card::cuda_cards().filter(|c| !c.is_empty());
        if requested.is_some() || cuda.is_some() {
            let mut adapters = cards_of(&instance, backends);
            let listed: Vec<card::Card> = adapters.iter().map(|(_, c)| c.clone()).collect();
            let ordinal = requested.unwrap_or(0);
            let no_adapter = |e: card::CardError| GpuError::NoAdapter { backends, hint: format!(" for card {ordinal}"), reason: e.to_string() };
            let chosen = match &cuda {
                Some(cuda) => {
                    let wanted = card::nth(ordinal, cuda).map_err(no_adapter)?;
                    card::adapter_for(wanted, &listed).map(|(k, m)| (k, card::CardInUse::new(ordinal, wanted, Some(m))))
                }
                None => {
                    let order = card::pci_order(&listed);
                    let in_order: Vec<card::Card> = order.iter().map(|&k| listed[k].clone()).collect();
                    card::nth(ordinal, &in_order).map(|c| (order[ordinal], card::CardInUse::new(ordinal, c, Some(card::Matched::Index))))
                }
            };
            match chosen {
                Ok((k, in_use)) => return Ok((adapters.swap_remove(k).0, Some(in_use))),
                // Nothing asked and no adapter is CUDA's card (GL, or a driver
                // without PCI bus info): wgpu's choice, as before; t2's shared
                // hand-off still checks the UUIDs.
                Err(_) if requested.is_none() => {}
                Err(e) => return Err(no_adapter(e)),
            }
        }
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
        let this = card_of(&adapter);
        Ok((adapter, Some(card::CardInUse::new(0, &this, None))))
    }

    pub fn from_adapter(adapter: &wgpu::Adapter) -> Result<Arc<Self>, GpuError> {
        Self::open(adapter, DeviceNeeds::Wgpu, None)
    }

    /// Opens `adapter` for `needs` (Wgpu or WgpuExternalMemory).
    fn open(adapter: &wgpu::Adapter, needs: DeviceNeeds, card: Option<card::CardInUse>) -> Result<Arc<Self>, GpuError> {
        let info = adapter.get_info();
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut features = wgpu::Features::empty();
        if timestamps {
            features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        let desc = wgpu::DeviceDescriptor {
            label: Some("clothbench"),
            required_features: features,
            required_limits: adapter.limits(),
            experimental_features: Default::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let device_error = |reason: String| GpuError::NoDevice { adapter: info.name.clone(), reason };
        let (device, queue) = match needs {
            // An adapter without what the hand-off needs is missing it; one that has it but fails to open fails.
            DeviceNeeds::WgpuExternalMemory => external::open_device(adapter, &desc).map_err(|e| match e {
                external::ExternalError::Unsupported(reason) => GpuError::Missing {
                    what: format!("a Vulkan device on {} opened with VK_KHR_external_memory_fd (the zero-copy hand-off to CUDA)", info.name),
                    reason,
                },
                other => device_error(other.to_string()),
            }),
            _ => pollster::block_on(adapter.request_device(&desc)).map_err(|e| device_error(e.to_string())),
        }?;
        DEVICES_OPENED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if let Some(c) = &card {
            card::opened_on(c.clone());
        }
        Ok(Arc::new(Self { device, queue, info, timestamps, opened_for: needs, card }))
    }

    pub fn describe(&self) -> String {
        let card = match &self.card {
            Some(c) => format!(", card {}{}", c.ordinal, c.pci_bus_id.as_ref().map(|p| format!(" at PCI {p}")).unwrap_or_default()),
            None => String::new(),
        };
        format!("{} ({:?}, driver {} {}{card})", self.info.name, self.info.backend, self.info.driver, self.info.driver_info)
    }
}

/// The backends to look on: `WGPU_BACKEND`, else the primary ones. Not GL
/// by default: its GLSL cannot load depth textures, which t1's collision
/// reads (WGPU_BACKEND=gl still asks for it, and t1 then reports the
/// validation error as unavailable).
fn backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY)
}

fn instance(backends: wgpu::Backends) -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    wgpu::Instance::new(desc)
}

/// The adapters and each one's card: the cards, not a software rasteriser
/// beside them (lavapipe where a GPU is).
fn cards_of(instance: &wgpu::Instance, backends: wgpu::Backends) -> Vec<(wgpu::Adapter, card::Card)> {
    let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
    if adapters.iter().any(|a| a.get_info().device_type != wgpu::DeviceType::Cpu) {
        adapters.retain(|a| a.get_info().device_type != wgpu::DeviceType::Cpu);
    }
    adapters
        .into_iter()
        .map(|a| {
            let c = card_of(&a);
            (a, c)
        })
        .collect()
}

/// The card behind an adapter: its name, UUID (Vulkan) and PCI bus id.
fn card_of(adapter: &wgpu::Adapter) -> card::Card {
    let info = adapter.get_info();
    card::Card { name: info.name, uuid: external::adapter_uuid(adapter), pci_bus_id: card::pci_bus_id(&info.device_pci_bus_id) }
}

/// The cards `--gpu N` numbers: CUDA's where there is a CUDA driver, else
/// the wgpu adapters in PCI order.
pub fn cards_here() -> Vec<card::Card> {
    // A CUDA driver with no device (a host without cards) numbers nothing: the adapters then.
    if let Some(cuda) = card::cuda_cards().filter(|c| !c.is_empty()) {
        return cuda;
    }
    let backends = backends();
    let listed: Vec<card::Card> = cards_of(&instance(backends), backends).into_iter().map(|(_, c)| c).collect();
    card::pci_order(&listed).into_iter().map(|k| listed[k].clone()).collect()
}

impl GpuContext {
    /// The card, for a summary (None: wgpu's own choice, nothing asked).
    pub fn card(&self) -> Option<&card::CardInUse> {
        self.card.as_ref()
    }
}

/// Measured streaming bandwidth of a card: bytes read plus bytes written per
/// second by a copy kernel over buffers larger than the caches.
#[derive(Debug, Clone, Copy)]
pub struct StreamBandwidth {
    /// B/s (read + write).
    pub bytes_per_s: f64,
    /// Bytes copied per dispatch (each counted once for the read, once for the write).
    pub buffer_bytes: u64,
}

impl GpuContext {
    /// Times a streaming copy (shaders/gpu/stream_copy.wgsl) over two buffers of
    /// up to 64 MiB (the adapter's binding limit permitting), best of five
    /// submissions of many dispatches each, so submit overhead is amortised.
    pub fn stream_bandwidth(&self) -> Result<StreamBandwidth, GpuError> {
        use wgpu::util::DeviceExt;
        let limits = self.device.limits();
        let bytes = (64u64 << 20).min(limits.max_storage_buffer_binding_size).min(limits.max_buffer_size) / 16 * 16;
        let words = (bytes / 16) as u32;
        let fail = |reason: String| GpuError::Device { adapter: self.info.name.clone(), reason };
        let src = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("stream copy src"),
            contents: &vec![1u8; bytes as usize],
            usage: wgpu::BufferUsages::STORAGE,
        });
        let dst = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("stream copy dst"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("stream_copy"), source: wgpu::ShaderSource::Wgsl(shaders::STREAM_COPY.into()) });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("stream_copy"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("stream copy"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: src.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: dst.as_entire_binding() },
            ],
        });
        let (gx, gy) = workgroup_grid(words, 256);
        let run = |dispatches: u32| -> Result<f64, GpuError> {
            let mut enc = self.device.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &group, &[]);
                for _ in 0..dispatches {
                    pass.dispatch_workgroups(gx, gy, 1);
                }
            }
            let t0 = std::time::Instant::now();
            self.queue.submit([enc.finish()]);
            self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| fail(e.to_string()))?;
            Ok(t0.elapsed().as_secs_f64())
        };
        run(1)?;
        // Aim at about 20 ms per submission: long next to submit overhead, short on lavapipe.
        let one = run(1)?.max(1e-6);
        let dispatches = ((0.02 / one).ceil() as u32).clamp(1, 500);
        let best = (0..5).map(|_| run(dispatches)).collect::<Result<Vec<_>, _>>()?.into_iter().fold(f64::INFINITY, f64::min);
        Ok(StreamBandwidth { bytes_per_s: 2.0 * bytes as f64 * dispatches as f64 / best, buffer_bytes: bytes })
    }
}

/// Workgroups covering `items` threads of `size` each, over two dimensions
/// (one is limited to 65535): (x, y) with x·y·size >= items. Shaders index
/// gid.x + gid.y · x · size and skip past the end.
pub fn workgroup_grid(items: u32, size: u32) -> (u32, u32) {
    let groups = items.div_ceil(size).max(1);
    let x = groups.min(65535);
    (x, groups.div_ceil(x))
}

#[cfg(test)]
mod tests {
    /// Guards t1's one-dimensional dispatch, which could not run more than
    /// 65535 × 64 = 4,194,240 vertices (2048×2048) on NVIDIA.
    #[test]
    fn the_workgroup_grid_covers_large_cloths_in_two_dimensions() {
        for n in [1u32, 64, 65, 4_194_240, 4_194_304, 16_777_216] {
            let (x, y) = super::workgroup_grid(n, 64);
            assert!(x <= 65535 && y <= 65535, "{n}: {x} x {y}");
            assert!(x as u64 * y as u64 * 64 >= n as u64, "{n}: {x} x {y} does not cover it");
        }
        assert_eq!(super::workgroup_grid(4_194_304, 64), (65535, 2));
    }
}
