//! The WGSL twin of the model: naga validates every shader without a GPU, and a
//! compute pass (lavapipe in CI) evaluates `shaders/ward.wgsl` on a grid of
//! directions and parameters and must match the Rust model.
//!
//! Tolerance: relative 2e-4 (or 1e-5 absolute for tiny values); directions within
//! 2 degrees of either horizon are excluded, where the cosine ratios amplify
//! single-precision differences between `exp`/`pow` implementations.

use std::path::Path;
use svbrdf_inspector::model::measurement::Surface;
use svbrdf_inspector::model::ward::specular_lobe;
use svbrdf_inspector::model::{LocalFrame, Vec3, WardParams};

fn shader(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("shaders")
            .join(name),
    )
    .unwrap()
}

fn validate(src: &str, what: &str) {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{what}: {e:?}"));
}

#[test]
fn naga_validates_every_shader() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let lib = shader("ward.wgsl");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "wgsl") {
            let src = std::fs::read_to_string(&p).unwrap();
            // Files other than the model library are appended to it, as the
            // renderer and this test do.
            let full = if p.ends_with("ward.wgsl") {
                src
            } else {
                format!("{lib}\n{src}")
            };
            validate(&full, &p.display().to_string());
            n += 1;
        }
    }
    assert!(n >= 2);
}

struct Case {
    surface: Surface,
    l: Vec3,
    v: Vec3,
}

fn cases() -> Vec<Case> {
    let dir = |theta: f32, phi: f32| {
        Vec3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        )
    };
    let mut out = Vec::new();
    let max_theta = 88f32.to_radians();
    for &(sx, sy) in &[(0.02, 0.02), (0.05, 0.3), (0.2, 0.2), (0.8, 0.4)] {
        for &f0 in &[0.04, 0.5, 0.95] {
            for &(nx, ny, alpha) in &[(0.0, 0.0, 0.0), (0.3, -0.2, 0.7), (-0.1, 0.4, -1.2)] {
                let n = Vec3::new(nx, ny, 1.0).normalize();
                let t_g = Vec3::new(1.0, 0.0, 0.2).normalize();
                let surface = Surface {
                    brdf: WardParams {
                        diffuse: [0.3, 0.5, 0.1],
                        specular: [1.0, 0.7, 0.4],
                        f0,
                        sigma_x: sx,
                        sigma_y: sy,
                    },
                    frame: LocalFrame::new(t_g, n, alpha),
                };
                for i in 0..6 {
                    for j in 0..6 {
                        let l = dir(i as f32 / 5.0 * max_theta, j as f32 * 1.1);
                        let v = dir(j as f32 / 5.0 * max_theta, 2.0 + i as f32 * 0.7);
                        out.push(Case { surface, l, v });
                    }
                }
            }
        }
    }
    out
}

fn rust_values(c: &Case) -> [f32; 4] {
    let m = c.surface.reflectance_factor(c.l, c.v);
    let f = &c.surface.frame;
    let b = &c.surface.brdf;
    [
        m[0],
        m[1],
        m[2],
        specular_lobe(b.f0, b.sigma_x, b.sigma_y, f.to_local(c.l), f.to_local(c.v)),
    ]
}

fn case_bytes(cases: &[Case]) -> Vec<u8> {
    let mut out = Vec::with_capacity(cases.len() * 128);
    for c in cases {
        let s = &c.surface;
        let v4 = |a: [f32; 3]| [a[0], a[1], a[2], 0.0];
        let rows = [
            v4(s.brdf.diffuse),
            v4(s.brdf.specular),
            [s.brdf.f0, s.brdf.sigma_x, s.brdf.sigma_y, 0.0],
            v4(s.frame.t.to_array()),
            v4(s.frame.b.to_array()),
            v4(s.frame.n.to_array()),
            v4(c.l.to_array()),
            v4(c.v.to_array()),
        ];
        for r in rows {
            for x in r {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
    }
    out
}

#[test]
fn compute_pass_matches_the_rust_model() {
    use egui_kittest::wgpu::{create_render_state, default_wgpu_setup};
    use egui_wgpu::wgpu;
    use egui_wgpu::wgpu::util::DeviceExt;

    let state = create_render_state(default_wgpu_setup(), egui_wgpu::RendererOptions::default());
    let (device, queue) = (&state.device, &state.queue);
    println!("adapter: {:?}", state.adapter.get_info());
    let cases = cases();
    let src = format!("{}\n{}", shader("ward.wgsl"), shader("ward_check.wgsl"));
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("ward_check"),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    let input = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("cases"),
        contents: &case_bytes(&cases),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let size = (cases.len() * 16) as u64;
    let output = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("results"),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("ward_check"),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: wgpu::PipelineCompilationOptions::default(),
        cache: None,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: input.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: output.as_entire_binding(),
            },
        ],
    });
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
    {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: None,
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(cases.len().div_ceil(64) as u32, 1, 1);
    }
    let bytes = svbrdf_inspector::gpu::device::read_buffers(device, queue, enc, &[(&output, size)])
        .unwrap()
        .remove(0);
    let gpu: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let mut worst = 0.0f32;
    for (k, c) in cases.iter().enumerate() {
        let want = rust_values(c);
        for j in 0..4 {
            let (a, b) = (gpu[4 * k + j], want[j]);
            let err = (a - b).abs();
            let tol = (2e-4_f32 * b.abs()).max(1e-5);
            worst = worst.max(err / b.abs().max(1e-3));
            assert!(err <= tol, "case {k} component {j}: gpu {a} rust {b}");
        }
    }
    println!(
        "{} cases, worst relative difference {worst:.2e}",
        cases.len()
    );
}
