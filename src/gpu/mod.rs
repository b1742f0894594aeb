//! The GPU re-renderer of the compare view: `shaders/panel.wgsl` (appended to
//! the model library `shaders/ward.wgsl`) draws one panel per pass: the measured
//! image, a fit under a measured observation (the measurement model of SPEC 3.4)
//! or under a free point light (radiance), or an error heat map, with zoom, pan,
//! exposure, tone mapping and a wipe between two of them.
//!
//! Maps live on the GPU as textures: albedos, F0 and validity in half floats
//! (their precision is far below the measurement noise), lobe widths, angles and
//! normals in f32 (narrow lobes are sensitive to them); per-pixel positions in
//! f32. The same [`Renderer`] draws inside egui (through [`PanelCallback`], an
//! egui-wgpu paint callback) and off screen (tests, `bench`).

use crate::model::Lighting;
use crate::model::{SvbrdfMaps, Vec3};
use eframe::egui_wgpu;
pub use eframe::wgpu;
use half::f16;
use wgpu::util::DeviceExt;

/// The WGSL source of the panel pipeline: the model library, then the panel.
pub const SHADER: &str = concat!(
    include_str!("../../shaders/ward.wgsl"),
    "\n",
    include_str!("../../shaders/panel.wgsl")
);

/// What one side of a panel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Show {
    /// The measured image of the observation.
    Measured,
    /// Fit A re-rendered.
    FitA,
    /// Fit B re-rendered.
    FitB,
    /// Heat map of fit A against the measurement.
    ErrorAMeasured,
    /// Heat map of fit B against the measurement.
    ErrorBMeasured,
    /// Heat map of fit A against fit B.
    ErrorAB,
}

impl Show {
    fn code(self) -> u32 {
        match self {
            Self::Measured => 0,
            Self::FitA => 1,
            Self::FitB => 2,
            Self::ErrorAMeasured => 3,
            Self::ErrorBMeasured => 4,
            Self::ErrorAB => 5,
        }
    }
}

/// How values become colours.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Tone {
    /// Exposure, then the sRGB curve.
    #[default]
    Srgb,
    /// Exposure, then the displayed brightness through a colour map.
    FalseColour,
    /// Linear values out (for a float target).
    Raw,
}

/// The error measure of heat maps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ErrorMeasure {
    /// |a - b|
    #[default]
    Absolute,
    /// (a - b)^2
    Squared,
    /// |a - b| / max(|b|, 1e-3)
    Relative,
}

impl ErrorMeasure {
    /// The measure on the CPU (the shader's twin), for colour bars and probes.
    #[must_use]
    pub fn of(self, a: f32, b: f32) -> f32 {
        let d = (a - b).abs();
        match self {
            Self::Absolute => d,
            Self::Squared => d * d,
            Self::Relative => d / b.abs().max(1e-3),
        }
    }
}

/// Everything that decides one panel's pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanelSpec {
    /// Left of the wipe (or everywhere).
    pub left: Show,
    /// Right of the wipe.
    pub right: Show,
    /// Wipe position across the panel in [0, 1], or `None`.
    pub wipe: Option<f32>,
    /// The light.
    pub lighting: Lighting,
    /// Exposure in stops.
    pub exposure_stops: f32,
    /// Tone mapping.
    pub tone: Tone,
    /// Error measure of heat maps.
    pub error: ErrorMeasure,
    /// The error at the top of the colour bar.
    pub error_scale: f32,
    /// The image region shown: uv of the panel's top-left corner and the uv
    /// extent across the panel.
    pub view: [f32; 4],
}

/// The uniform block of `shaders/panel.wgsl` (`struct Panel`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PanelUniform {
    view: [f32; 4],
    light: [f32; 4],
    camera: [f32; 4],
    weights: [f32; 4],
    tone: [f32; 4],
    modes: [u32; 4],
    size: [u32; 4],
}

impl PanelSpec {
    /// The uniform block for an image of `width` x `height` drawn into a target
    /// that does (`srgb_target`) or does not encode sRGB itself.
    #[must_use]
    pub fn uniform(&self, width: usize, height: usize, srgb_target: bool) -> PanelUniform {
        let (light, camera, weights) = match self.lighting {
            Lighting::Observation(o) => (
                [o.led_mm.x, o.led_mm.y, o.led_mm.z, 0.0],
                [o.camera_mm.x, o.camera_mm.y, o.camera_mm.z, 0.0],
                [
                    o.weights[0],
                    o.weights[1],
                    o.weights[2],
                    o.colour.map_or(-1.0, |c| c as f32),
                ],
            ),
            Lighting::Free(f) => (
                [f.light_mm.x, f.light_mm.y, f.light_mm.z, 1.0],
                [
                    f.camera_mm.x,
                    f.camera_mm.y,
                    f.camera_mm.z,
                    f.reference_distance_mm,
                ],
                [0.0, 0.0, 0.0, -1.0],
            ),
        };
        PanelUniform {
            view: self.view,
            light,
            camera,
            weights,
            tone: [
                self.exposure_stops.exp2(),
                self.error_scale,
                self.wipe.map_or(2.0, |w| w.clamp(0.0, 1.0)),
                if srgb_target { 1.0 } else { 0.0 },
            ],
            modes: [
                self.left.code(),
                self.right.code(),
                match self.tone {
                    Tone::Srgb => 0,
                    Tone::FalseColour => 1,
                    Tone::Raw => 2,
                },
                match self.error {
                    ErrorMeasure::Absolute => 0,
                    ErrorMeasure::Squared => 1,
                    ErrorMeasure::Relative => 2,
                },
            ],
            size: [width as u32, height as u32, 0, 0],
        }
    }
}

/// A fit packed for the GPU (the layout of `shaders/panel.wgsl`'s fit groups).
pub struct FitPack {
    /// Width and height.
    pub size: (usize, usize),
    /// diffuse RGB + validity, 4 halves per pixel.
    pub diffuse: Vec<f16>,
    /// specular RGB + F0, 4 halves per pixel.
    pub specular: Vec<f16>,
    /// The local frame's tangent t + sigma_x.
    pub lobe: Vec<f32>,
    /// The local frame's normal n + sigma_y.
    pub normal: Vec<f32>,
}

impl FitPack {
    /// Packs `maps`, with each pixel's local frame from [`SvbrdfMaps::frame`]
    /// (the one implementation of SPEC 3.2).
    #[must_use]
    pub fn new(maps: &SvbrdfMaps) -> Self {
        let n = maps.len();
        let mut diffuse = Vec::with_capacity(4 * n);
        let mut specular = Vec::with_capacity(4 * n);
        let mut lobe = Vec::with_capacity(4 * n);
        let mut normal = Vec::with_capacity(4 * n);
        for i in 0..n {
            let d = maps.diffuse[i];
            let valid = if maps.is_valid(i) { 1.0 } else { 0.0 };
            diffuse.extend([d[0], d[1], d[2], valid].map(f16::from_f32));
            let s = maps.specular[i];
            specular.extend([s[0], s[1], s[2], maps.f0[i]].map(f16::from_f32));
            let f = maps.frame(i);
            lobe.extend([f.t.x, f.t.y, f.t.z, maps.sigma[i][0]]);
            normal.extend([f.n.x, f.n.y, f.n.z, maps.sigma[i][1]]);
        }
        Self {
            size: (maps.width, maps.height),
            diffuse,
            specular,
            lobe,
            normal,
        }
    }

    /// One invalid pixel: what a panel binds when it shows no fit.
    #[must_use]
    pub fn empty() -> Self {
        Self {
            size: (1, 1),
            diffuse: vec![f16::ZERO; 4],
            specular: vec![f16::ZERO; 4],
            lobe: vec![1.0, 0.0, 0.0, 0.1],
            normal: vec![0.0, 0.0, 1.0, 0.1],
        }
    }
}

/// The colour map of heat maps and false colour (the twin of `inferno` in
/// `shaders/panel.wgsl`), t in [0, 1], as linear-free display values in [0, 1].
#[must_use]
pub fn inferno(t: f32) -> [f32; 3] {
    const C: [[f32; 3]; 7] = [
        [0.000_218_940_37, 0.001_651_004_6, -0.019_480_898],
        [0.106_513_42, 0.563_956_44, 3.932_712_4],
        [11.602_493, -3.972_854, -15.942_394],
        [-41.703_995, 17.436_4, 44.354_145],
        [77.162_94, -33.402_36, -81.807_31],
        [-71.319_43, 32.626_064, 73.209_52],
        [25.131_126, -12.242_669, -23.070_325],
    ];
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut v = C[6][c];
        for k in (0..6).rev() {
            v = C[k][c] + t * v;
        }
        *o = v.clamp(0.0, 1.0);
    }
    out
}

/// [`inferno`] as 8-bit sRGB-encoded colour.
#[must_use]
pub fn inferno8(t: f32) -> [u8; 3] {
    inferno(t).map(|c| (c * 255.0 + 0.5) as u8)
}

/// Why the renderer cannot take some data.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GpuError {
    /// The image is larger than the device's textures can be.
    #[error("{width} x {height} px is larger than this GPU's largest texture ({max} px)")]
    TooLarge {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// The device limit.
        max: u32,
    },
    /// Data of another size than the material's.
    #[error("{what} is {got} values, the material needs {want}")]
    Size {
        /// What was given.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The expected length.
        want: usize,
    },
    /// No device could be created (off-screen use).
    #[error("no GPU device: {0}")]
    NoDevice(String),
}

struct MaterialTextures {
    width: usize,
    height: usize,
    measured: wgpu::Texture,
    bind_group: wgpu::BindGroup,
}

/// The most panels drawn in one frame.
pub const MAX_PANELS: usize = 8;

/// The panel pipeline with the current material's textures, its fits and a
/// uniform buffer per panel.
pub struct Renderer {
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    format: wgpu::TextureFormat,
    /// One pipeline per (left, right, tone, wipe), made when first needed.
    pipelines: std::collections::HashMap<PipelineKey, wgpu::RenderPipeline>,
    layouts: [wgpu::BindGroupLayout; 4],
    srgb_target: bool,
    material: Option<MaterialTextures>,
    fits: Vec<wgpu::BindGroup>,
    empty_fit: wgpu::BindGroup,
    panels: Vec<(wgpu::Buffer, wgpu::BindGroup, PipelineKey)>,
    /// What the caller uploaded (material generation, fits), to skip uploads.
    pub key: Option<(u64, u64)>,
    /// Which observation the measured texture holds.
    pub measured_key: Option<(u64, usize)>,
}

/// The override constants of one panel pipeline: left mode, right mode, tone,
/// wipe.
type PipelineKey = (u32, u32, u32, bool);

fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn texture_with_data(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    (width, height): (usize, usize),
    format: wgpu::TextureFormat,
    bytes: &[u8],
) -> wgpu::Texture {
    device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: width as u32,
                height: height as u32,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytes,
    )
}

fn view(t: &wgpu::Texture) -> wgpu::TextureView {
    t.create_view(&wgpu::TextureViewDescriptor::default())
}

impl Renderer {
    /// Builds the pipeline for targets of `format`.
    #[must_use]
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue, format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("panel.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let material = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("panel material"),
            entries: &[texture_entry(0), texture_entry(1)],
        });
        let fit = |label| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &[
                    texture_entry(0),
                    texture_entry(1),
                    texture_entry(2),
                    texture_entry(3),
                ],
            })
        };
        let fit_a = fit("panel fit A");
        let fit_b = fit("panel fit B");
        let uniform = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("panel uniform"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("panel"),
            bind_group_layouts: &[Some(&material), Some(&fit_a), Some(&fit_b), Some(&uniform)],
            immediate_size: 0,
        });
        let layouts = [material, fit_a, fit_b, uniform];
        let empty_fit = Self::fit_group(device, queue, &layouts[1], &FitPack::empty());
        Self {
            module,
            layout,
            format,
            pipelines: std::collections::HashMap::new(),
            layouts,
            srgb_target: format.is_srgb(),
            material: None,
            fits: Vec::new(),
            empty_fit,
            panels: Vec::new(),
            key: None,
            measured_key: None,
        }
    }

    fn pipeline(&self, device: &wgpu::Device, key: PipelineKey) -> wgpu::RenderPipeline {
        let constants = [
            ("LEFT_MODE", f64::from(key.0)),
            ("RIGHT_MODE", f64::from(key.1)),
            ("TONE", f64::from(key.2)),
            ("WIPE", if key.3 { 1.0 } else { 0.0 }),
        ];
        let options = wgpu::PipelineCompilationOptions {
            constants: &constants,
            ..Default::default()
        };
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("panel"),
            layout: Some(&self.layout),
            vertex: wgpu::VertexState {
                module: &self.module,
                entry_point: Some("vs_main"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleStrip,
                ..Default::default()
            },
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &self.module,
                entry_point: Some("fs_main"),
                compilation_options: options,
                targets: &[Some(wgpu::ColorTargetState {
                    format: self.format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    }

    fn fit_group(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        layout: &wgpu::BindGroupLayout,
        pack: &FitPack,
    ) -> wgpu::BindGroup {
        let half = wgpu::TextureFormat::Rgba16Float;
        let full = wgpu::TextureFormat::Rgba32Float;
        let parts: [(&str, wgpu::TextureFormat, &[u8]); 4] = [
            ("fit diffuse", half, bytemuck::cast_slice(&pack.diffuse)),
            ("fit specular", half, bytemuck::cast_slice(&pack.specular)),
            ("fit tangent", full, bytemuck::cast_slice(&pack.lobe)),
            ("fit normal", full, bytemuck::cast_slice(&pack.normal)),
        ];
        let t = parts.map(|(label, format, bytes)| {
            texture_with_data(device, queue, label, pack.size, format, bytes)
        });
        let views: Vec<_> = t.iter().map(view).collect();
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("fit"),
            layout,
            entries: &(0..4)
                .map(|k| wgpu::BindGroupEntry {
                    binding: k as u32,
                    resource: wgpu::BindingResource::TextureView(&views[k]),
                })
                .collect::<Vec<_>>(),
        })
    }

    /// Uploads a material's pixel positions (mm); its measured image starts
    /// masked everywhere. Drops the fits of the material before.
    pub fn set_material(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        width: usize,
        height: usize,
        positions_mm: &[Vec3],
    ) -> Result<(), GpuError> {
        let max = device.limits().max_texture_dimension_2d;
        if width.max(height) > max as usize || width == 0 || height == 0 {
            return Err(GpuError::TooLarge { width, height, max });
        }
        if positions_mm.len() != width * height {
            return Err(GpuError::Size {
                what: "the position map",
                got: positions_mm.len(),
                want: width * height,
            });
        }
        let pos: Vec<f32> = positions_mm
            .iter()
            .flat_map(|p| [p.x, p.y, p.z, 1.0])
            .collect();
        let positions = texture_with_data(
            device,
            queue,
            "positions",
            (width, height),
            wgpu::TextureFormat::Rgba32Float,
            bytemuck::cast_slice(&pos),
        );
        let masked = vec![-1.0f32; width * height];
        let measured = texture_with_data(
            device,
            queue,
            "measured",
            (width, height),
            wgpu::TextureFormat::R32Float,
            bytemuck::cast_slice(&masked),
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("material"),
            layout: &self.layouts[0],
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&view(&positions)),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&view(&measured)),
                },
            ],
        });
        self.material = Some(MaterialTextures {
            width,
            height,
            measured,
            bind_group,
        });
        self.fits.clear();
        self.key = None;
        self.measured_key = None;
        Ok(())
    }

    /// The size of the uploaded material.
    #[must_use]
    pub fn size(&self) -> Option<(usize, usize)> {
        self.material.as_ref().map(|m| (m.width, m.height))
    }

    /// Replaces the measured image shown (row-major, -1 for masked).
    pub fn set_measured(&mut self, queue: &wgpu::Queue, values: &[f32]) -> Result<(), GpuError> {
        let Some(m) = &self.material else {
            return Ok(());
        };
        if values.len() != m.width * m.height {
            return Err(GpuError::Size {
                what: "the measured image",
                got: values.len(),
                want: m.width * m.height,
            });
        }
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &m.measured,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(values),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * m.width as u32),
                rows_per_image: Some(m.height as u32),
            },
            wgpu::Extent3d {
                width: m.width as u32,
                height: m.height as u32,
                depth_or_array_layers: 1,
            },
        );
        Ok(())
    }

    /// Uploads the fits panels may show (slot = index); each must have the
    /// material's size.
    pub fn set_fits(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        fits: &[&SvbrdfMaps],
    ) -> Result<(), GpuError> {
        let size = self.size().unwrap_or((0, 0));
        let mut groups = Vec::with_capacity(fits.len());
        for f in fits {
            if (f.width, f.height) != size {
                return Err(GpuError::Size {
                    what: "a fit",
                    got: f.len(),
                    want: size.0 * size.1,
                });
            }
            groups.push(Self::fit_group(
                device,
                queue,
                &self.layouts[1],
                &FitPack::new(f),
            ));
        }
        self.fits = groups;
        Ok(())
    }

    /// Writes panel `index`'s uniform block (before the pass that draws it).
    pub fn prepare_panel(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        index: usize,
        spec: &PanelSpec,
    ) {
        let Some((w, h)) = self.size() else { return };
        while self.panels.len() <= index.min(MAX_PANELS - 1) {
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("panel uniform"),
                contents: bytemuck::bytes_of(&PanelUniform::zeroed_default()),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            });
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("panel uniform"),
                layout: &self.layouts[3],
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffer.as_entire_binding(),
                }],
            });
            self.panels.push((buffer, group, (0, 0, 0, false)));
        }
        let u = spec.uniform(w, h, self.srgb_target);
        let key = (u.modes[0], u.modes[1], u.modes[2], spec.wipe.is_some());
        if !self.pipelines.contains_key(&key) {
            let p = self.pipeline(device, key);
            self.pipelines.insert(key, p);
        }
        let slot = &mut self.panels[index.min(MAX_PANELS - 1)];
        slot.2 = key;
        queue.write_buffer(&slot.0, 0, bytemuck::bytes_of(&u));
    }

    /// Draws panel `index` (prepared) over the pass's viewport with fits in
    /// slots `fit_a` and `fit_b` (none: an invalid fit).
    pub fn paint(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        index: usize,
        fit_a: Option<usize>,
        fit_b: Option<usize>,
    ) {
        let (Some(m), Some((_, uniform, key))) =
            (&self.material, self.panels.get(index.min(MAX_PANELS - 1)))
        else {
            return;
        };
        let Some(pipeline) = self.pipelines.get(key) else {
            return;
        };
        let fit = |s: Option<usize>| s.and_then(|k| self.fits.get(k)).unwrap_or(&self.empty_fit);
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &m.bind_group, &[]);
        pass.set_bind_group(1, fit(fit_a), &[]);
        pass.set_bind_group(2, fit(fit_b), &[]);
        pass.set_bind_group(3, uniform, &[]);
        pass.draw(0..4, 0..1);
    }
}

impl PanelUniform {
    fn zeroed_default() -> Self {
        bytemuck::Zeroable::zeroed()
    }
}

/// An egui-wgpu paint callback that draws one panel with the [`Renderer`]
/// kept in the egui renderer's callback resources.
pub struct PanelCallback {
    /// Panel slot (its uniform buffer).
    pub index: usize,
    /// What it shows.
    pub spec: PanelSpec,
    /// Fit slots.
    pub fit_a: Option<usize>,
    /// Fit slots.
    pub fit_b: Option<usize>,
}

impl egui_wgpu::CallbackTrait for PanelCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(r) = resources.get_mut::<Renderer>() {
            r.prepare_panel(device, queue, self.index, &self.spec);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(r) = resources.get::<Renderer>() {
            r.paint(pass, self.index, self.fit_a, self.fit_b);
        }
    }
}

/// A device for off-screen rendering (tests, `bench`): the first adapter
/// egui-wgpu picks, without a window.
pub fn headless() -> Result<egui_wgpu::RenderState, GpuError> {
    let setup =
        egui_wgpu::WgpuSetup::CreateNew(egui_wgpu::WgpuSetupCreateNew::without_display_handle());
    let instance = pollster::block_on(setup.new_instance());
    pollster::block_on(egui_wgpu::RenderState::create(
        &egui_wgpu::WgpuConfiguration {
            wgpu_setup: setup,
            ..Default::default()
        },
        &instance,
        None,
        egui_wgpu::RendererOptions::default(),
    ))
    .map_err(|e| GpuError::NoDevice(e.to_string()))
}

/// An off-screen target with a read-back buffer.
pub struct Target {
    /// The texture drawn into.
    pub texture: wgpu::Texture,
    /// Its view.
    pub view: wgpu::TextureView,
    /// Width and height.
    pub size: (u32, u32),
    /// Bytes per pixel of its format.
    pub texel_bytes: u32,
}

impl Target {
    /// A `width` x `height` render target of `format` that can be copied out.
    #[must_use]
    pub fn new(
        device: &wgpu::Device,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> Self {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("off-screen panel"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = view(&texture);
        Self {
            texture,
            view,
            size: (width, height),
            texel_bytes: format.block_copy_size(None).unwrap_or(4),
        }
    }

    /// Records a pass that draws panel `index` over the whole target.
    pub fn draw(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        renderer: &Renderer,
        index: usize,
        fit_a: Option<usize>,
        fit_b: Option<usize>,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("off-screen panel"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &self.view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        renderer.paint(&mut pass, index, fit_a, fit_b);
    }

    /// Copies the target out (waits for the GPU): rows of `width` texels.
    #[must_use]
    pub fn read(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Vec<u8> {
        let (w, h) = self.size;
        let row = w * self.texel_bytes;
        let padded =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: u64::from(padded * h),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        queue.submit([enc.finish()]);
        let slice = buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let _ = device.poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(std::time::Duration::from_mins(1)),
        });
        let mut out = Vec::with_capacity((row * h) as usize);
        if matches!(rx.recv(), Ok(Ok(()))) {
            let data = slice.get_mapped_range().expect("mapped read-back").to_vec();
            for y in 0..h as usize {
                let start = y * padded as usize;
                out.extend_from_slice(&data[start..start + row as usize]);
            }
        }
        out
    }
}

/// Waits until the GPU has finished everything submitted.
pub fn wait(device: &wgpu::Device) {
    let _ = device.poll(wgpu::PollType::Wait {
        submission_index: None,
        timeout: Some(std::time::Duration::from_mins(1)),
    });
}

/// The uv region a panel of `panel` points shows of a `width` x `height`
/// image, centred at uv `centre` with `zoom` times the fitting scale: the
/// view of [`PanelSpec`].
#[must_use]
pub fn view_rect(
    panel: (f32, f32),
    width: usize,
    height: usize,
    centre: (f32, f32),
    zoom: f32,
) -> [f32; 4] {
    let fit = (panel.0 / width as f32).min(panel.1 / height as f32);
    let scale = fit * zoom.max(1e-3);
    let ext_x = panel.0 / (scale * width as f32);
    let ext_y = panel.1 / (scale * height as f32);
    [centre.0 - 0.5 * ext_x, centre.1 - 0.5 * ext_y, ext_x, ext_y]
}

/// The image pixel under a point at `frag` (in [0, 1] over the panel) for the
/// view `view`, if it is inside the image.
#[must_use]
pub fn pixel_at(
    view: [f32; 4],
    frag: (f32, f32),
    width: usize,
    height: usize,
) -> Option<(usize, usize)> {
    let u = view[0] + frag.0 * view[2];
    let v = view[1] + frag.1 * view[3];
    if !(0.0..1.0).contains(&u) || !(0.0..1.0).contains(&v) {
        return None;
    }
    Some((
        ((u * width as f32) as usize).min(width - 1),
        ((v * height as f32) as usize).min(height - 1),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uniform_block_matches_the_wgsl_layout() {
        // 7 vec4 of 16 bytes, in the order of `struct Panel`.
        assert_eq!(std::mem::size_of::<PanelUniform>(), 7 * 16);
        let module = naga::front::wgsl::parse_str(SHADER).expect("panel shader parses");
        let panel = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Panel"))
            .expect("struct Panel");
        match &panel.1.inner {
            naga::TypeInner::Struct { members, span } => {
                assert_eq!(*span as usize, std::mem::size_of::<PanelUniform>());
                let names: Vec<_> = members.iter().map(|m| m.name.clone().unwrap()).collect();
                assert_eq!(
                    names,
                    [
                        "view", "light", "camera", "weights", "tone", "modes", "size"
                    ]
                );
            }
            other => panic!("Panel is {other:?}"),
        }
    }

    #[test]
    fn view_fits_the_image_and_maps_pixels_back() {
        // A 200 x 100 image in a 400 x 400 panel: width fits, height centred.
        let v = view_rect((400.0, 400.0), 200, 100, (0.5, 0.5), 1.0);
        assert_eq!(v, [0.0, -0.5, 1.0, 2.0]);
        assert_eq!(pixel_at(v, (0.0, 0.25), 200, 100), Some((0, 0)));
        assert_eq!(pixel_at(v, (0.999, 0.74), 200, 100), Some((199, 98)));
        assert_eq!(pixel_at(v, (0.5, 0.1), 200, 100), None);
        // Zoom 4 about the centre shows a quarter of the width.
        let z = view_rect((400.0, 400.0), 200, 100, (0.5, 0.5), 4.0);
        assert!((z[2] - 0.25).abs() < 1e-6 && (z[0] - 0.375).abs() < 1e-6);
    }

    #[test]
    fn inferno_runs_dark_to_bright() {
        let lum = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        let mut last = -1.0;
        for k in 0..=20 {
            let l = lum(inferno(k as f32 / 20.0));
            assert!(l > last, "not increasing at {k}");
            last = l;
        }
        assert!(lum(inferno(0.0)) < 0.01 && lum(inferno(1.0)) > 0.9);
        assert_eq!(inferno(f32::NAN), inferno(0.0));
    }

    #[test]
    fn error_measures() {
        assert!((ErrorMeasure::Absolute.of(0.3, 0.5) - 0.2).abs() < 1e-7);
        assert!((ErrorMeasure::Squared.of(0.3, 0.5) - 0.04).abs() < 1e-7);
        assert!((ErrorMeasure::Relative.of(0.3, 0.5) - 0.4).abs() < 1e-6);
    }

    #[test]
    fn packing_keeps_validity_and_the_frame() {
        let p = crate::model::WardParams {
            diffuse: [0.4, 0.3, 0.2],
            specular: [0.1; 3],
            f0: 0.5,
            sigma_x: 0.03,
            sigma_y: 0.2,
        };
        let mut maps = SvbrdfMaps::uniform(4, 3, 4.0, 3.0, &p);
        // A ramp along x: slope 0.5 mm/mm at a 1 mm pitch.
        for (i, h) in maps.height_map_mm.iter_mut().enumerate() {
            *h = 0.5 * (i % 4) as f32;
        }
        let mut validity = vec![1.0; 12];
        validity[5] = 0.0;
        maps.validity = Some(validity);
        let pack = FitPack::new(&maps);
        assert_eq!(pack.diffuse[4 * 5 + 3].to_f32(), 0.0);
        assert_eq!(pack.diffuse[3].to_f32(), 1.0);
        for i in [0, 5, 6] {
            let f = maps.frame(i);
            assert_eq!(&pack.lobe[4 * i..4 * i + 4], &[f.t.x, f.t.y, f.t.z, 0.03]);
            assert_eq!(&pack.normal[4 * i..4 * i + 4], &[f.n.x, f.n.y, f.n.z, 0.2]);
        }
        assert!((pack.specular[3].to_f32() - 0.5).abs() < 1e-3);
    }
}
