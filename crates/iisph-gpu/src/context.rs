//! Device set-up: one adapter, one device with the adapter's real limits, one queue.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::Error;

/// Gives Mesa's Vulkan drivers (lavapipe included) a runtime directory where none is set:
/// without one they print "error: XDG_RUNTIME_DIR is invalid or not set" on headless
/// machines, which reads like one of ours. The temporary directory serves. Call it first
/// thing in a program (the CLI's `main`, the Python module's import), before any thread
/// that reads the environment starts: setting a variable while another thread reads the
/// environment is a data race in libc.
pub fn default_xdg_runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
}

/// The GPU device the solver runs on. A clone shares the device, its fault record and its
/// compiled modules (wgpu's handles are reference-counted), for many runs on one device.
#[derive(Clone)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// The device writes timestamps around compute passes (TIMESTAMP_QUERY).
    pub timestamps: bool,
    /// Fragment stages may promise conservative depth (SHADER_EARLY_DEPTH_TEST, every
    /// Vulkan device): the sphere impostors' `@early_depth_test`, stripped where not.
    pub early_depth: bool,
    pub adapter: wgpu::Adapter,
    /// The first device loss or uncaptured error, recorded by wgpu's callbacks (which
    /// would otherwise panic) and turned into [`Error::DeviceLost`] by [`Self::check`].
    fault: Arc<Mutex<Option<String>>>,
    /// Each composed shader compiled once per device (`wgsl::pass_module`): several entry
    /// points share a file (solve.wgsl three, radix_sort.wgsl two, ...).
    modules: Arc<Mutex<HashMap<String, wgpu::ShaderModule>>>,
}

impl GpuContext {
    /// The highest-performance adapter on any native backend, with a device that asks for
    /// the adapter's own limits (lavapipe allows 128 MiB storage bindings, discrete GPUs
    /// far more; the defaults would cap every scene at the WebGPU minimum).
    ///
    /// Every context of the process comes from one `wgpu::Instance`, made the first time:
    /// an instance per context loads the Vulkan loader and driver again each time, and on
    /// the H200 (driver 580) the 46th or so in one process failed with "vulkan
    /// drivers/libraries could not be loaded" (`iisph bench`'s gallery runs).
    pub fn new() -> Result<Self, Error> {
        static INSTANCE: std::sync::OnceLock<wgpu::Instance> = std::sync::OnceLock::new();
        let instance = INSTANCE.get_or_init(|| {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
            wgpu::Instance::new(desc)
        });
        Self::on(instance, None)
    }

    /// A context whose adapter can present to `window`, and the window's surface (the
    /// viewer).
    pub fn for_window(window: std::sync::Arc<winit::window::Window>) -> Result<(Self, wgpu::Surface<'static>), Error> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
        let instance = wgpu::Instance::new(desc);
        let surface = instance.create_surface(window).map_err(|e| Error::NoAdapter(format!("cannot draw into the window: {e}")))?;
        Ok((Self::on(&instance, Some(&surface))?, surface))
    }

    fn on(instance: &wgpu::Instance, surface: Option<&wgpu::Surface>) -> Result<Self, Error> {
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: surface,
            ..Default::default()
        }))
        .map_err(|e| Error::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let wanted = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::SHADER_EARLY_DEPTH_TEST | wgpu::Features::PIPELINE_STATISTICS_QUERY;
        let features = adapter.features() & wanted;
        let timestamps = features.contains(wgpu::Features::TIMESTAMP_QUERY);
        let early_depth = features.contains(wgpu::Features::SHADER_EARLY_DEPTH_TEST);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("iisph"),
            required_features: features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| Error::Device { adapter: info.name.clone(), reason: e.to_string() })?;
        log::info!("GPU adapter: {} ({:?}, {:?})", info.name, info.backend, info.device_type);
        let fault: Arc<Mutex<Option<String>>> = Arc::default();
        // A loss replaces an earlier error (the errors it causes can be reported first).
        let record = |fault: &Arc<Mutex<Option<String>>>, replace: bool| {
            let fault = fault.clone();
            move |what: String| {
                let mut slot = fault.lock().unwrap_or_else(|e| e.into_inner());
                if replace || slot.is_none() {
                    *slot = Some(what);
                }
            }
        };
        let lost = record(&fault, true);
        device.set_device_lost_callback(move |reason, message| {
            lost(format!("device lost ({reason:?}){}{message}", if message.is_empty() { "" } else { ": " }))
        });
        let uncaptured = record(&fault, false);
        // wgpu's errors span several lines ("Validation Error", "Caused by: ..."): one line.
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let text = e.to_string();
            let line: Vec<&str> = text.split_whitespace().collect();
            uncaptured(line.join(" ").chars().take(300).collect())
        }));
        Ok(Self { device, queue, info, limits, timestamps, early_depth, adapter, fault, modules: Arc::default() })
    }

    /// The shader module `name`, made by `make` the first time it is asked for.
    pub(crate) fn module(&self, name: &str, make: impl FnOnce() -> wgpu::ShaderModule) -> wgpu::ShaderModule {
        let mut modules = self.modules.lock().unwrap_or_else(|e| e.into_inner());
        modules.entry(name.to_string()).or_insert_with(make).clone()
    }

    /// Fails once the device has been lost or reported an error.
    pub fn check(&self) -> Result<(), Error> {
        match self.fault.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            Some(what) => Err(Error::DeviceLost(format!("{} on {}", what, self.info.name))),
            None => Ok(()),
        }
    }

    /// Fault injection, for testing that a lost device is caught: destroys the device.
    #[doc(hidden)]
    pub fn inject_device_loss(&self) {
        self.device.destroy();
    }

    /// Device-local memory in bytes (the sum of the device-local heaps), where the backend
    /// reports it (Vulkan: lavapipe reports host memory). wgpu itself reports no total.
    pub fn device_memory(&self) -> Option<u64> {
        // SAFETY: the HAL adapter is only borrowed for one read-only query while `self`
        // keeps the wgpu adapter alive.
        let hal = unsafe { self.adapter.as_hal::<wgpu::hal::api::Vulkan>() }?;
        let instance = hal.shared_instance().raw_instance();
        // SAFETY: the physical device belongs to this instance, which outlives the call.
        let props = unsafe { instance.get_physical_device_memory_properties(hal.raw_physical_device()) };
        let heaps = &props.memory_heaps[..props.memory_heap_count as usize];
        let total = heaps.iter().filter(|h| h.flags.contains(ash::vk::MemoryHeapFlags::DEVICE_LOCAL)).map(|h| h.size).sum();
        Some(total).filter(|&t| t > 0)
    }

    /// Whether the adapter is a CPU emulation (lavapipe, WARP, SwiftShader).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// "name (backend)", for summaries.
    pub fn adapter_name(&self) -> String {
        format!("{} ({:?})", self.info.name, self.info.backend)
    }

    /// Copies `size` bytes of `buffer` back to the CPU (blocking).
    pub fn read_buffer(&self, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, Error> {
        self.read_buffer_range(buffer, 0, size)
    }

    /// Copies `size` bytes of `buffer` from byte `offset` (both multiples of 4) to the host.
    pub fn read_buffer_range(&self, buffer: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>, Error> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        encoder.copy_buffer_to_buffer(buffer, offset, &staging, 0, size);
        self.queue.submit([encoder.finish()]);
        self.map_read(&staging)
    }

    /// Waits for the queue, maps a MAP_READ buffer and copies it out.
    pub fn map_read(&self, staging: &wgpu::Buffer) -> Result<Vec<u8>, Error> {
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        let waited = self.device.poll(wgpu::PollType::wait_indefinitely());
        self.check()?;
        waited.map_err(|e| Error::Readback(e.to_string()))?;
        rx.recv().map_err(|e| Error::Readback(e.to_string()))?.map_err(|e| Error::Readback(e.to_string()))?;
        let data = staging.get_mapped_range(..).map_err(|e| Error::Readback(e.to_string()))?.to_vec();
        staging.unmap();
        Ok(data)
    }

    /// A storage buffer initialised with `data`.
    pub fn storage_buffer(&self, label: &str, data: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: data,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST | extra,
        })
    }
}
