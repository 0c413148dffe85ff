use crate::error::GpuError;
use std::future::Future;
use std::sync::Arc;

/// Waits for a future that wgpu resolves on native platforms without an event loop (adapter and
/// device requests): polls it until it is ready.
pub(crate) fn block_on<F: Future>(future: F) -> F::Output {
    let mut future = std::pin::pin!(future);
    let mut context = std::task::Context::from_waker(std::task::Waker::noop());
    loop {
        if let std::task::Poll::Ready(value) = future.as_mut().poll(&mut context) {
            return value;
        }
        std::thread::yield_now();
    }
}

/// A wgpu device and queue, with the adapter's description. Cheap to clone (shared).
#[derive(Clone)]
pub struct GpuContext {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) limits: wgpu::Limits,
    info: Arc<wgpu::AdapterInfo>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.description())
            .finish()
    }
}

impl GpuContext {
    /// The first adapter wgpu finds (a high-performance one preferred) on the backends of this
    /// build (Vulkan, Metal or DX12; `WGPU_BACKEND` narrows them), with the adapter's own limits.
    ///
    /// Without any adapter the error names the backends tried and how to fall back to the CPU.
    pub fn new() -> Result<Self, GpuError> {
        Self::with_descriptor(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
    }

    /// The first adapter on `backends` only (e.g. `wgpu::Backends::VULKAN`).
    pub fn with_backends(backends: wgpu::Backends) -> Result<Self, GpuError> {
        let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
        descriptor.backends = backends;
        Self::with_descriptor(descriptor)
    }

    fn with_descriptor(descriptor: wgpu::InstanceDescriptor) -> Result<Self, GpuError> {
        let tried = backend_names(descriptor.backends);
        let instance = wgpu::Instance::new(descriptor);
        let adapter = block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| GpuError::NoAdapter {
            tried,
            reason: e.to_string(),
        })?;
        let limits = adapter.limits();
        let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("meshfree"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Self {
            device,
            queue,
            limits,
            info: Arc::new(adapter.get_info()),
        })
    }

    /// The adapter: name, type and backend, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Cpu, Vulkan)".
    pub fn description(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.device_type, self.info.backend
        )
    }

    /// Whether the adapter is a software rasteriser on the CPU (Mesa's lavapipe, WARP…).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// The limits the device was created with (the adapter's own).
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }
}

fn backend_names(backends: wgpu::Backends) -> String {
    let names: Vec<&str> = [
        (wgpu::Backends::VULKAN, "Vulkan"),
        (wgpu::Backends::METAL, "Metal"),
        (wgpu::Backends::DX12, "DX12"),
        (wgpu::Backends::GL, "GL"),
        (wgpu::Backends::BROWSER_WEBGPU, "WebGPU"),
    ]
    .iter()
    .filter(|(b, _)| backends.contains(*b))
    .map(|&(_, name)| name)
    .collect();
    if names.is_empty() {
        "none (WGPU_BACKEND selects no backend)".into()
    } else {
        names.join(", ")
    }
}
