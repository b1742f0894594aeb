//! The learned fit's network on a GPU: the set encoder (`shaders/encoder.wgsl`,
//! appended to the model library `shaders/ward.wgsl`) and the CNN
//! (`shaders/cnn.wgsl`, one convolution per dispatch) as compute shaders.
//!
//! Chosen at run time ([`NetworkDevice`]): by default only where the adapter is
//! a real GPU (discrete or integrated), so the CPU path stays the default and
//! the reference; `SVBRDF_INSPECTOR_NETWORK=gpu` (or `fit --network-device
//! gpu`) forces it on any adapter, lavapipe included, which is how the test
//! checks that both paths agree. What stays on the CPU: the per-pixel inputs
//! beside the pooled tokens (`tokens::pixel_inputs`: a selection of the darker
//! 60 % and small least-squares solves in f64), the heads' activations and the
//! refinement.
//!
//! The encoder uploads the observation stacks band by band, as they are stored
//! (8 x 8 tiles, every image of a tile contiguous, f16), so nothing is
//! converted or copied on the CPU and a band fits the adapter's largest
//! storage buffer; the CPU's pass over the same band (the per-pixel inputs)
//! runs while the GPU pools.

use super::EncoderWeights;
use crate::io::observations::{ObservationStack, TILE as STACK_TILE};
use crate::learned::net::{ConvWeights, ENCODER_WIDTH, Net, RAW_OUTPUTS};
use crate::learned::tokens::{ImageKind, Place, TOKEN_FEATURES, TokenSource};
use eframe::wgpu;
use wgpu::util::DeviceExt;

/// The encoder's WGSL: the model library, then the encoder.
pub const ENCODER_SHADER: &str = concat!(
    include_str!("../../../shaders/ward.wgsl"),
    "\n",
    include_str!("../../../shaders/encoder.wgsl")
);

/// The CNN's WGSL.
pub const CNN_SHADER: &str = include_str!("../../../shaders/cnn.wgsl");

/// Where the learned fit runs its network (set encoder and CNN).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NetworkDevice {
    /// A real GPU where there is one, else the CPU (the default).
    Auto,
    /// The CPU (the reference).
    Cpu,
    /// The GPU, whatever the adapter (lavapipe included); an error where none
    /// opens.
    Gpu,
}

impl NetworkDevice {
    /// The environment variable that sets the default (`auto`, `cpu`, `gpu`).
    pub const ENV: &'static str = "SVBRDF_INSPECTOR_NETWORK";

    /// What a GPU failure's message adds: how to run on the CPU instead.
    pub const CPU_HINT: &'static str = "to run the network on the CPU, pass --network-device cpu or set SVBRDF_INSPECTOR_NETWORK=cpu";

    /// Parses `auto`, `cpu` or `gpu`.
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" | "" => Some(Self::Auto),
            "cpu" => Some(Self::Cpu),
            "gpu" => Some(Self::Gpu),
            _ => None,
        }
    }

    /// The name [`NetworkDevice::parse`] reads.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
        }
    }

    /// The choice of [`NetworkDevice::ENV`] (auto where unset); an error
    /// naming the variable where it holds anything else.
    pub fn from_env() -> Result<Self, String> {
        let v = std::env::var(Self::ENV).unwrap_or_default();
        Self::parse(&v).ok_or_else(|| format!("{}={v:?}: expected auto, cpu or gpu", Self::ENV))
    }
}

/// One convolution on the GPU: its shape and its weights (then biases).
struct GpuConv {
    shape: ConvWeights,
    weights: wgpu::Buffer,
}

/// The network's weights on a GPU and the two pipelines.
pub struct GpuNetwork {
    device: wgpu::Device,
    queue: wgpu::Queue,
    encode: wgpu::ComputePipeline,
    conv: wgpu::ComputePipeline,
    encoder_weights: wgpu::Buffer,
    layers: Vec<GpuConv>,
    blocks: usize,
    /// The largest storage buffer one binding may hold (bytes).
    max_binding: u64,
    /// The adapter, in words (name, backend, type), recorded in fit.json.
    pub adapter: String,
}

fn storage(device: &wgpu::Device, label: &str, bytes: &[u8]) -> wgpu::Buffer {
    // A binding may not be empty.
    let bytes = if bytes.is_empty() {
        &[0u8; 4][..]
    } else {
        bytes
    };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytes,
        usage: wgpu::BufferUsages::STORAGE,
    })
}

fn uniform(device: &wgpu::Device, words: &[u32]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("network params"),
        contents: bytemuck::cast_slice(words),
        usage: wgpu::BufferUsages::UNIFORM,
    })
}

fn output(device: &wgpu::Device, label: &str, bytes: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(4),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

fn pipeline(device: &wgpu::Device, label: &str, src: &str, entry: &str) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: None,
        module: &module,
        entry_point: Some(entry),
        compilation_options: wgpu::PipelineCompilationOptions::default(),
        cache: None,
    })
}

fn bind(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    buffers: &[&wgpu::Buffer],
) -> wgpu::BindGroup {
    let entries: Vec<_> = buffers
        .iter()
        .enumerate()
        .map(|(k, b)| wgpu::BindGroupEntry {
            binding: k as u32,
            resource: b.as_entire_binding(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

/// Workgroups of 64 for `n` invocations (the shaders read `id.x` only: bands
/// and tiles are sized to fit the 65 535 groups of one dimension).
fn groups(n: usize) -> u32 {
    n.div_ceil(64) as u32
}

impl GpuNetwork {
    /// Opens a GPU for `net` as `choice` asks: `Ok(None)` for the CPU (asked
    /// for, or `Auto` without a real GPU); an error where `Gpu` was asked for
    /// and no adapter opens.
    pub fn open(
        choice: NetworkDevice,
        net: &Net,
        encoder: &EncoderWeights,
    ) -> Result<Option<Self>, String> {
        if choice == NetworkDevice::Cpu {
            return Ok(None);
        }
        let adapter = match (choice, crate::gpu::device::compute_adapter(true)) {
            (_, Some(a)) if crate::gpu::device::adapter_rank(a.get_info().device_type) <= 1 => a,
            (NetworkDevice::Gpu, Some(a)) => a,
            (NetworkDevice::Gpu, None) => {
                return Err(
                    "the network was asked to run on the GPU, but no GPU adapter was found".into(),
                );
            }
            _ => return Ok(None),
        };
        let (device, queue, adapter) =
            crate::gpu::device::open_device(&adapter, "learned network")?;
        Ok(Some(Self::new(device, queue, adapter, net, encoder)))
    }

    /// The network's weights uploaded to `device`.
    #[must_use]
    pub fn new(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter: String,
        net: &Net,
        encoder: &EncoderWeights,
    ) -> Self {
        let mut enc = Vec::with_capacity((TOKEN_FEATURES + 1) * ENCODER_WIDTH);
        for row in &encoder.w {
            enc.extend_from_slice(row);
        }
        enc.extend_from_slice(&encoder.b);
        let encoder_weights = storage(&device, "encoder weights", bytemuck::cast_slice(&enc));
        let (stem, blocks, head) = net.conv_weights();
        let n_blocks = blocks.len();
        let layers = std::iter::once(stem)
            .chain(blocks.into_iter().flatten())
            .chain(std::iter::once(head))
            .map(|shape| GpuConv {
                weights: storage(
                    &device,
                    "conv weights",
                    bytemuck::cast_slice(&shape.weights),
                ),
                shape,
            })
            .collect();
        let limits = device.limits();
        let max_binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        Self {
            encode: pipeline(&device, "set encoder", ENCODER_SHADER, "encode"),
            conv: pipeline(&device, "cnn", CNN_SHADER, "conv"),
            device,
            queue,
            encoder_weights,
            layers,
            blocks: n_blocks,
            max_binding,
            adapter,
        }
    }

    /// Pixel rows per encoder band for `source`: a multiple of the stacks'
    /// tile edge whose upload fits one binding (and at most 64 MiB, so a
    /// band's upload and the CPU's pass over it overlap) and whose pixels fit
    /// one dispatch dimension.
    #[must_use]
    pub fn band_rows(&self, source: &TokenSource<'_>) -> usize {
        let (first, second, _) = source.stacks();
        let images = first
            .images()
            .max(second.map_or(0, ObservationStack::images))
            .max(1);
        let tile_row_bytes = (first.tiles().0 * STACK_TILE * STACK_TILE * images * 2) as u64;
        let budget = self.max_binding.min(64 << 20);
        let by_bytes = (budget / tile_row_bytes.max(1)).max(1) as usize;
        let by_dispatch = (65_535 * 64 / (source.width() * STACK_TILE).max(1)).max(1);
        by_bytes.min(by_dispatch) * STACK_TILE
    }

    /// The set encoder over pixel rows `row0 .. row0 + rows` (`row0` a
    /// multiple of the stacks' tile edge): per pixel, `2 E + 1` pooled values
    /// (row-major) and the valid token count.
    pub fn encode_band(
        &self,
        source: &TokenSource<'_>,
        row0: usize,
        rows: usize,
    ) -> Result<(Vec<f32>, Vec<u32>), String> {
        self.guarded(|| self.encode_band_unguarded(source, row0, rows))
    }

    fn encode_band_unguarded(
        &self,
        source: &TokenSource<'_>,
        row0: usize,
        rows: usize,
    ) -> Result<(Vec<f32>, Vec<u32>), String> {
        let (first, second, positions) = source.stacks();
        let w = source.width();
        let (ty0, ty1) = (row0 / STACK_TILE, (row0 + rows).div_ceil(STACK_TILE));
        let first_data = first.tile_rows(ty0, ty1);
        let second_data = second.map_or(&[][..], |s| s.tile_rows(ty0, ty1));
        let mut image_words: Vec<u8> = Vec::with_capacity(source.images.len() * 48);
        let place = |p: Place| match p {
            Place::Point(q) => [q.x, q.y, q.z, 1.0],
            Place::Direction(d) => [d.x, d.y, d.z, 0.0],
        };
        for g in &source.images {
            let (kind, index) = match g.kind {
                ImageKind::Pan { k, .. } => (0u32, k as u32),
                ImageKind::Colour { k } => (1, 3 * k as u32),
                ImageKind::Directional { k } => (2, 3 * k as u32),
            };
            image_words.extend_from_slice(bytemuck::cast_slice(&place(g.light)));
            image_words.extend_from_slice(bytemuck::cast_slice(&place(g.camera)));
            image_words.extend_from_slice(bytemuck::cast_slice(&[kind, index, 0, 0]));
        }
        let pos: Vec<[f32; 4]> = (row0..row0 + rows)
            .flat_map(|r| (0..w).map(move |c| (r, c)))
            .map(|(r, c)| {
                positions.map_or([0.0; 4], |p| {
                    let q = p[r * w + c];
                    [q.x, q.y, q.z, 0.0]
                })
            })
            .collect();
        let d = &self.device;
        let params = uniform(
            d,
            &[
                w as u32,
                row0 as u32,
                rows as u32,
                first.tiles().0 as u32,
                first.images() as u32,
                second.map_or(0, ObservationStack::images) as u32,
                source.images.len() as u32,
                source.images.len() as u32,
            ],
        );
        let first_buf = storage(d, "first stack", bytemuck::cast_slice(first_data));
        let second_buf = storage(d, "second stack", bytemuck::cast_slice(second_data));
        let images_buf = storage(d, "images", &image_words);
        let pos_buf = storage(d, "positions", bytemuck::cast_slice(&pos));
        let c = 2 * ENCODER_WIDTH + 1;
        let pixels = w * rows;
        let pooled = output(d, "pooled", (pixels * c * 4) as u64);
        let counts = output(d, "counts", (pixels * 4) as u64);
        let group = bind(
            d,
            &self.encode,
            &[
                &params,
                &first_buf,
                &second_buf,
                &images_buf,
                &pos_buf,
                &self.encoder_weights,
                &pooled,
                &counts,
            ],
        );
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            pass.set_pipeline(&self.encode);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(groups(pixels), 1, 1);
        }
        let parts = self.read_back(
            enc,
            &[
                (&pooled, (pixels * c * 4) as u64),
                (&counts, (pixels * 4) as u64),
            ],
        )?;
        Ok((
            bytemuck::pod_collect_to_vec::<u8, f32>(&parts[0]),
            bytemuck::pod_collect_to_vec::<u8, u32>(&parts[1]),
        ))
    }

    /// The CNN on one tile: `input` [channels][h][w] (the pooled features,
    /// then the per-pixel inputs) -> the head's output [`RAW_OUTPUTS`][h][w],
    /// without the prior that [`Net::forward_pooled`] adds.
    pub fn cnn(&self, input: &[f32], w: usize, h: usize) -> Result<Vec<f32>, String> {
        self.guarded(|| self.cnn_unguarded(input, w, h))
    }

    fn cnn_unguarded(&self, input: &[f32], w: usize, h: usize) -> Result<Vec<f32>, String> {
        let d = &self.device;
        let plane = w * h;
        let width = self.layers.first().map_or(0, |l| l.shape.cout);
        let cin = self.layers.first().map_or(0, |l| l.shape.cin);
        if input.len() != cin * plane {
            return Err(format!(
                "the CNN's input holds {} values, expected {cin} channels of {w} x {h}",
                input.len()
            ));
        }
        let x_in = storage(d, "cnn input", bytemuck::cast_slice(input));
        let bufs: Vec<wgpu::Buffer> = (0..3)
            .map(|_| output(d, "cnn activations", (plane * width * 4) as u64))
            .collect();
        let out = output(d, "cnn output", (plane * RAW_OUTPUTS * 4) as u64);
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        let mut run = |layer: &GpuConv,
                       input: &wgpu::Buffer,
                       residual: Option<&wgpu::Buffer>,
                       relu: bool,
                       out: &wgpu::Buffer| {
            let s = &layer.shape;
            let params = uniform(
                d,
                &[
                    s.cin as u32,
                    s.cout as u32,
                    s.k as u32,
                    s.dilation as u32,
                    w as u32,
                    h as u32,
                    s.pad as u32,
                    u32::from(relu),
                    u32::from(residual.is_some()),
                    0,
                    0,
                    0,
                ],
            );
            let group = bind(
                d,
                &self.conv,
                &[
                    &params,
                    input,
                    &layer.weights,
                    residual.unwrap_or(input),
                    out,
                ],
            );
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            pass.set_pipeline(&self.conv);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(groups(plane * s.cout), 1, 1);
        };
        // x = relu(stem(input)); per block x = relu(x + b(relu(a(x)))).
        let (mut x, t, mut y) = (0usize, 1usize, 2usize);
        run(&self.layers[0], &x_in, None, true, &bufs[x]);
        for b in 0..self.blocks {
            run(&self.layers[1 + 2 * b], &bufs[x], None, true, &bufs[t]);
            run(
                &self.layers[2 + 2 * b],
                &bufs[t],
                Some(&bufs[x]),
                true,
                &bufs[y],
            );
            std::mem::swap(&mut x, &mut y);
        }
        run(
            &self.layers[1 + 2 * self.blocks],
            &bufs[x],
            None,
            false,
            &out,
        );
        let parts = self.read_back(enc, &[(&out, (plane * RAW_OUTPUTS * 4) as u64)])?;
        Ok(bytemuck::pod_collect_to_vec::<u8, f32>(&parts[0]))
    }

    /// Runs `work` with the device's validation and out-of-memory errors
    /// captured (wgpu would panic on them): a work too large for the adapter
    /// becomes an error.
    fn guarded<T>(&self, work: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
        let memory = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let result = work();
        let refused = pollster::block_on(validation.pop());
        let out_of_memory = pollster::block_on(memory.pop());
        match refused.or(out_of_memory) {
            Some(e) => Err(format!(
                "the GPU ({}) refused the network's work: {e}",
                self.adapter
            )),
            None => result,
        }
    }

    /// Submits `enc` and reads `buffers` back ([`crate::gpu::device::read_buffers`]).
    fn read_back(
        &self,
        enc: wgpu::CommandEncoder,
        buffers: &[(&wgpu::Buffer, u64)],
    ) -> Result<Vec<Vec<u8>>, String> {
        crate::gpu::device::read_buffers(&self.device, &self.queue, enc, buffers)
            .map_err(|e| format!("the GPU network: {e}"))
    }
}
