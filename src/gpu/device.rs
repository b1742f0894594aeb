//! The one home of this program's GPU plumbing: which adapter a compute job
//! gets, how its device opens, and how results come back to the CPU. The
//! learned network (`learned::infer::gpu`) and the renderer's off-screen
//! targets ([`super::Target`]) both go through here; the window's renderer
//! draws on the device eframe opened for the window.

#[allow(clippy::wildcard_imports)]
use super::*;

/// How long a read-back waits for the GPU before it gives up.
pub const READ_BACK_TIMEOUT: std::time::Duration = std::time::Duration::from_mins(5);

/// The instance compute jobs use: Vulkan, Metal and DX12 only, unless
/// `WGPU_BACKEND` names another. The GL backend loads libEGL, whose exit-time
/// destructor corrupted the heap while worker threads shut down (`batch fit
/// --method learned` ended in SIGSEGV about once in 40 runs), and a GL
/// adapter is never the compute device we want.
#[must_use]
pub fn compute_instance() -> (wgpu::Instance, wgpu::Backends) {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        desc.backends = wgpu::Backends::PRIMARY;
    }
    let backends = desc.backends;
    (wgpu::Instance::new(desc), backends)
}

/// How much an adapter is preferred for compute (0 best): a discrete GPU,
/// then an integrated one, a virtual one, anything else, a CPU driver last.
#[must_use]
pub fn adapter_rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// The best adapter for compute: a real GPU (discrete or integrated), or with
/// `any` whatever adapter there is (a CPU driver such as lavapipe included).
#[must_use]
pub fn compute_adapter(any: bool) -> Option<wgpu::Adapter> {
    let (instance, backends) = compute_instance();
    let adapters = pollster::block_on(instance.enumerate_adapters(backends));
    adapters
        .into_iter()
        .min_by_key(|a| adapter_rank(a.get_info().device_type))
        .filter(|a| any || adapter_rank(a.get_info().device_type) <= 1)
}

/// Opens `adapter`'s device with its own limits; the device, its queue and a
/// description of the adapter ("name (backend, type)").
pub fn open_device(
    adapter: &wgpu::Adapter,
    label: &str,
) -> Result<(wgpu::Device, wgpu::Queue, String), String> {
    let info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some(label),
        required_limits: adapter.limits(),
        ..Default::default()
    }))
    .map_err(|e| format!("the GPU adapter {} did not open: {e}", info.name))?;
    let described = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
    Ok((device, queue, described))
}

/// Submits `enc` (which fills `readback`, a `MAP_READ` buffer), waits for the
/// GPU and returns `readback`'s bytes.
pub fn map_read(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    enc: wgpu::CommandEncoder,
    readback: &wgpu::Buffer,
) -> Result<Vec<u8>, String> {
    queue.submit([enc.finish()]);
    let slice = readback.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(READ_BACK_TIMEOUT),
        })
        .map_err(|e| format!("the GPU did not finish: {e}"))?;
    rx.recv()
        .map_err(|e| e.to_string())?
        .map_err(|e| format!("the GPU's result could not be read: {e}"))?;
    let data = slice
        .get_mapped_range()
        .map_err(|e| format!("the GPU's result could not be read: {e:?}"))?
        .to_vec();
    readback.unmap();
    Ok(data)
}

/// Submits `enc` with a copy of each of `buffers` (buffer, bytes; bytes a
/// multiple of 4) into one read-back buffer, waits once, and returns their
/// bytes.
pub fn read_buffers(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    mut enc: wgpu::CommandEncoder,
    buffers: &[(&wgpu::Buffer, u64)],
) -> Result<Vec<Vec<u8>>, String> {
    let total: u64 = buffers.iter().map(|b| b.1).sum();
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("read-back"),
        size: total.max(4),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut at = 0;
    for &(buffer, bytes) in buffers {
        enc.copy_buffer_to_buffer(buffer, 0, &readback, at, bytes);
        at += bytes;
    }
    let data = map_read(device, queue, enc, &readback)?;
    let mut at = 0;
    Ok(buffers
        .iter()
        .map(|&(_, bytes)| {
            let part = data[at..at + bytes as usize].to_vec();
            at += bytes as usize;
            part
        })
        .collect())
}

/// Waits until the GPU has finished everything submitted.
pub fn wait(device: &wgpu::Device) {
    let _ = device.poll(wgpu::PollType::Wait {
        submission_index: None,
        timeout: Some(READ_BACK_TIMEOUT),
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_gpus_rank_before_virtual_and_cpu_adapters() {
        use wgpu::DeviceType as T;
        let mut all = [
            T::Cpu,
            T::Other,
            T::VirtualGpu,
            T::IntegratedGpu,
            T::DiscreteGpu,
        ];
        all.sort_by_key(|t| adapter_rank(*t));
        assert_eq!(all[0], T::DiscreteGpu);
        assert_eq!(all[4], T::Cpu);
        assert!(adapter_rank(T::IntegratedGpu) <= 1 && adapter_rank(T::VirtualGpu) > 1);
    }
}
