//! The renderer: the material's and fits' textures on the GPU, the pipelines
//! per target format, one uniform buffer per panel, and the record of what the
//! textures hold (the caller's ids), so that `sync_*` upload only what changed.

#[allow(clippy::wildcard_imports)]
use super::*;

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

pub(super) struct MaterialTextures {
    width: usize,
    height: usize,
    measured: wgpu::Texture,
    bind_group: wgpu::BindGroup,
}

/// A fit must have the material's size.
fn check_fit_size(f: &SvbrdfMaps, size: (usize, usize)) -> Result<(), GpuError> {
    if (f.width, f.height) == size {
        Ok(())
    } else {
        Err(GpuError::Size {
            what: "a fit",
            got: f.len(),
            want: size.0 * size.1,
        })
    }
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
    /// The fits [`Renderer::sync_fits`] uploaded, with their bind groups: a
    /// fit passed again (the same `Arc`, kept alive here, so the pointer
    /// names it) is not packed and uploaded again.
    kept_fits: Vec<(std::sync::Arc<SvbrdfMaps>, wgpu::BindGroup)>,
    /// Fits packed and uploaded so far (for tests and the frame log).
    fits_packed: u64,
    /// Packs made elsewhere (a worker thread) for fits about to be synced.
    offered: Vec<(std::sync::Arc<SvbrdfMaps>, FitPack)>,
    empty_fit: wgpu::BindGroup,
    panels: Vec<(wgpu::Buffer, wgpu::BindGroup, PipelineKey)>,
    /// What the textures hold, so that `sync_*` upload only what changed.
    uploaded: Uploaded,
}

/// The caller's names for what the renderer's textures hold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Uploaded {
    /// The material (an id the caller changes when it loads another).
    material: Option<u64>,
    /// The version of its fits.
    fits: Option<u64>,
    /// The observation in the measured texture (the caller's key: an index,
    /// and whether it is a colour image's three channels).
    measured: Option<(usize, bool)>,
}

/// The override constants of one panel pipeline: left mode, right mode, tone,
/// wipe.
pub(super) type PipelineKey = (u32, u32, u32, bool);

pub(super) fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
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

pub(super) fn texture_with_data(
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

pub(super) fn view(t: &wgpu::Texture) -> wgpu::TextureView {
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
            kept_fits: Vec::new(),
            fits_packed: 0,
            offered: Vec::new(),
            empty_fit,
            panels: Vec::new(),
            uploaded: Uploaded::default(),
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
        // RGB (a grey image in all three), alpha unused.
        let masked = vec![-1.0f32; 4 * width * height];
        let measured = texture_with_data(
            device,
            queue,
            "measured",
            (width, height),
            wgpu::TextureFormat::Rgba32Float,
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
        self.kept_fits.clear();
        self.uploaded = Uploaded::default();
        Ok(())
    }

    /// Uploads the material `id` names unless it is the one uploaded (which
    /// keeps its fits and measured image). True when it uploaded.
    pub fn sync_material(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        id: u64,
        (width, height): (usize, usize),
        positions_mm: &[Vec3],
    ) -> Result<bool, GpuError> {
        if self.uploaded.material == Some(id) {
            return Ok(false);
        }
        self.set_material(device, queue, width, height, positions_mm)?;
        self.uploaded.material = Some(id);
        Ok(true)
    }

    /// Uploads the fits unless `version` of this material's fits is the one
    /// uploaded. True when it uploaded.
    pub fn sync_fits(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        version: u64,
        fits: &[std::sync::Arc<SvbrdfMaps>],
    ) -> Result<bool, GpuError> {
        if self.uploaded.fits == Some(version) {
            return Ok(false);
        }
        self.uploaded.fits = None;
        let size = self.size().unwrap_or((0, 0));
        let mut kept = Vec::with_capacity(fits.len());
        for f in fits {
            check_fit_size(f, size)?;
            let group = if let Some((_, g)) = self
                .kept_fits
                .iter()
                .find(|(k, _)| std::sync::Arc::ptr_eq(k, f))
            {
                g.clone()
            } else {
                self.fits_packed += 1;
                let pack = match self
                    .offered
                    .iter()
                    .position(|(k, _)| std::sync::Arc::ptr_eq(k, f))
                {
                    Some(k) => self.offered.swap_remove(k).1,
                    None => FitPack::new(f),
                };
                Self::fit_group(device, queue, &self.layouts[1], &pack)
            };
            kept.push((f.clone(), group));
        }
        self.fits = kept.iter().map(|(_, g)| g.clone()).collect();
        self.kept_fits = kept;
        self.offered.clear();
        self.uploaded.fits = Some(version);
        Ok(true)
    }

    /// Offers the pack of `maps` made elsewhere (`FitPack::new` on a worker
    /// thread), so that the next [`Renderer::sync_fits`] that meets this fit
    /// (the same `Arc`) uploads it without packing on the caller's thread.
    pub fn offer_pack(&mut self, maps: std::sync::Arc<SvbrdfMaps>, pack: FitPack) {
        if pack.size == (maps.width, maps.height) {
            self.offered.push((maps, pack));
        }
    }

    /// How many fits were packed and uploaded so far: [`Renderer::sync_fits`]
    /// does not count a fit it already holds.
    #[must_use]
    pub fn fits_packed(&self) -> u64 {
        self.fits_packed
    }

    /// Uploads the measured image the caller calls `key` (an observation,
    /// and whether it is a colour image's RGB) unless it is the one uploaded
    /// for this material. True when it uploaded.
    pub fn sync_measured(
        &mut self,
        queue: &wgpu::Queue,
        key: (usize, bool),
        rgb: &[[f32; 3]],
    ) -> Result<bool, GpuError> {
        if self.uploaded.measured == Some(key) {
            return Ok(false);
        }
        self.set_measured_rgb(queue, rgb)?;
        self.uploaded.measured = Some(key);
        Ok(true)
    }

    /// The size of the uploaded material.
    #[must_use]
    pub fn size(&self) -> Option<(usize, usize)> {
        self.material.as_ref().map(|m| (m.width, m.height))
    }

    /// Replaces the measured image shown with a grey one (row-major, -1 for
    /// masked).
    pub fn set_measured(&mut self, queue: &wgpu::Queue, values: &[f32]) -> Result<(), GpuError> {
        let rgb: Vec<[f32; 3]> = values.iter().map(|&v| [v; 3]).collect();
        self.set_measured_rgb(queue, &rgb)
    }

    /// Replaces the measured image shown with a colour image's three
    /// channels (row-major; a pixel is masked where any channel is -1).
    pub fn set_measured_rgb(
        &mut self,
        queue: &wgpu::Queue,
        rgb: &[[f32; 3]],
    ) -> Result<(), GpuError> {
        self.uploaded.measured = None;
        let values: Vec<f32> = rgb.iter().flat_map(|c| [c[0], c[1], c[2], 1.0]).collect();
        let Some(m) = &self.material else {
            return Ok(());
        };
        if rgb.len() != m.width * m.height {
            return Err(GpuError::Size {
                what: "the measured image",
                got: rgb.len(),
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
            bytemuck::cast_slice(&values),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(16 * m.width as u32),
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
        self.uploaded.fits = None;
        self.kept_fits.clear();
        let size = self.size().unwrap_or((0, 0));
        let mut groups = Vec::with_capacity(fits.len());
        for f in fits {
            check_fit_size(f, size)?;
            self.fits_packed += 1;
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
