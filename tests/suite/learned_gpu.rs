//! Issue 20: the learned fit's encoder and CNN as WGSL compute shaders agree
//! with the CPU network (the reference), here on Mesa's lavapipe; the choice of
//! device at run time.

use super::common;
use svbrdf_inspector::io::observations::INVALID;
use svbrdf_inspector::io::ubofab::Material;
use svbrdf_inspector::learned::Variant;
use svbrdf_inspector::learned::infer::{EncoderWeights, LearnedModel, fit_learned};
use svbrdf_inspector::learned::infer::{GpuNetwork, NetworkDevice};
use svbrdf_inspector::learned::net::EXTRA_INPUTS;
use svbrdf_inspector::learned::tokens::{PixelScratch, TokenSource};

fn material(size: usize) -> (common::TempDir, Material) {
    let dir = common::TempDir::new("learned-gpu");
    // Pixel (3, 5) has no observation at all, pixel (6, 9) only its colour
    // images' first channel masked (that colour token drops out).
    let mut m = common::material_with_an_empty_pixel(dir.path(), size, 21);
    for k in (0..m.poly.images()).step_by(3) {
        m.poly.set(k, 6, 9, INVALID);
    }
    (dir, m)
}

fn gpu_of(model: &LearnedModel) -> GpuNetwork {
    GpuNetwork::open(
        NetworkDevice::Gpu,
        &model.net,
        &EncoderWeights::of(&model.net),
    )
    .expect("a wgpu adapter (lavapipe in CI)")
    .expect("asked for the GPU")
}

/// The encoder shader pools every pixel's tokens as the CPU does: same valid
/// counts, pooled values within 2e-5 + 2e-5 |value| (the GPU's `log`,
/// `normalize` and fused multiply-adds round differently), over two bands of
/// a 20 px wide material (tiles cut by its edge).
#[test]
fn gpu_encoder_agrees_with_the_cpu_encoder() {
    let (_dir, m) = material(20);
    let model = LearnedModel::shipped(Variant::Patch).unwrap();
    let gpu = gpu_of(&model);
    println!("adapter: {}", gpu.adapter);
    let src = TokenSource::new(&m);
    let weights = EncoderWeights::of(&model.net);
    let c = model.header.config.pooled();
    let mut scratch = PixelScratch::default();
    let mut worst = 0.0f32;
    for (row0, rows) in [(0, 8), (8, 12)] {
        let (pooled, counts) = gpu.encode_band(&src, row0, rows).unwrap();
        assert_eq!(pooled.len(), 20 * rows * c);
        for r in 0..rows {
            for col in 0..20 {
                let mut toks = Vec::new();
                src.for_each_token(col, row0 + r, &mut scratch, |t| toks.push(t.features));
                let mut want = vec![0.0f32; c];
                let n = weights.pool(toks.iter(), src.images.len(), &mut want);
                let i = r * 20 + col;
                assert_eq!(counts[i] as usize, n, "pixel ({col}, {})", row0 + r);
                for (k, (&got, &w)) in pooled[i * c..(i + 1) * c].iter().zip(&want).enumerate() {
                    let err = (got - w).abs();
                    worst = worst.max(err / w.abs().max(1e-3));
                    assert!(
                        err <= 2e-5 + 2e-5 * w.abs(),
                        "pixel ({col}, {}) value {k}: gpu {got} cpu {w}",
                        row0 + r
                    );
                }
            }
        }
    }
    let (_, counts) = gpu.encode_band(&src, 0, 8).unwrap();
    assert_eq!(counts[5 * 20 + 3], 0, "the masked pixel has no token");
    println!("encoder: worst relative difference {worst:.2e}");
}

/// The CNN shader (stem, dilated residual blocks, head) plus the prior equals
/// burn's forward pass on the same tile within 1e-4 + 1e-4 |value|.
#[test]
fn gpu_cnn_agrees_with_burn() {
    let model = LearnedModel::shipped(Variant::Patch).unwrap();
    let gpu = gpu_of(&model);
    let (w, h) = (23usize, 17usize);
    let channels = model.header.config.pooled() + EXTRA_INPUTS;
    let pairs = common::cnn_against_burn(&model, (w, h), |input| gpu.cnn(input, w, h).unwrap());
    let mut worst = 0.0f32;
    for (i, (g, e)) in pairs.into_iter().enumerate() {
        let err = (g - e).abs();
        worst = worst.max(err / e.abs().max(1e-3));
        assert!(err <= 1e-4 + 1e-4 * e.abs(), "output {i}: gpu {g} burn {e}");
    }
    println!("cnn: worst relative difference {worst:.2e}");
    // A tile too large for one dispatch, and an input of the wrong size, are
    // errors (wgpu would panic on the first).
    let err = gpu
        .cnn(&vec![0.0; channels * 4000 * 40], 4000, 40)
        .unwrap_err();
    assert!(err.contains("refused"), "{err}");
    let err = gpu.cnn(&[0.0; 10], w, h).unwrap_err();
    assert!(err.contains("expected"), "{err}");
}

/// The whole learned fit with its network on the GPU gives the CPU's maps
/// (the network's own, no refinement): the pooled features are kept in f16
/// on both paths, so the GPU's last-bit differences may round one step apart;
/// every parameter agrees within 2e-3 (relative for the lobe widths), and the
/// fit records where its network ran. `auto` on a software adapter stays on
/// the CPU.
#[test]
fn gpu_learned_fit_gives_the_cpu_maps() {
    let (_dir, m) = material(20);
    let src = TokenSource::new(&m);
    let mut model = LearnedModel::shipped(Variant::Patch).unwrap();
    model.solve_albedos = false;
    model.network_device = Some(NetworkDevice::Cpu);
    let (cpu, cpu_stats) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    assert_eq!(cpu_stats.network_device, "cpu");
    model.network_device = Some(NetworkDevice::Gpu);
    let (gpu, gpu_stats) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    assert!(
        gpu_stats.network_device.starts_with("gpu: "),
        "{}",
        gpu_stats.network_device
    );
    assert_eq!(gpu.validity, cpu.validity);
    let mut worst = 0.0f32;
    let mut check = |what: &str, i: usize, g: f32, c: f32, scale: f32| {
        let err = (g - c).abs() / scale;
        worst = worst.max(err);
        assert!(err <= 2e-3, "{what} of pixel {i}: gpu {g} cpu {c}");
    };
    for i in 0..20 * 20 {
        for k in 0..3 {
            check("diffuse", i, gpu.diffuse[i][k], cpu.diffuse[i][k], 1.0);
            check("specular", i, gpu.specular[i][k], cpu.specular[i][k], 1.0);
            check("normal", i, gpu.normal[i][k], cpu.normal[i][k], 1.0);
        }
        for k in 0..2 {
            check(
                "sigma",
                i,
                gpu.sigma[i][k],
                cpu.sigma[i][k],
                cpu.sigma[i][k],
            );
        }
        check("f0", i, gpu.f0[i], cpu.f0[i], 1.0);
        // The angle of a near-isotropic lobe is ill-defined: compare it
        // weighted by the anisotropy.
        let aniso =
            1.0 - cpu.sigma[i][0].min(cpu.sigma[i][1]) / cpu.sigma[i][0].max(cpu.sigma[i][1]);
        let d = svbrdf_inspector::model::frame::wrap_alpha(gpu.alpha[i] - cpu.alpha[i]);
        check("alpha", i, d * aniso, 0.0, 1.0);
    }
    println!("fit: worst difference {worst:.2e}");
    model.network_device = Some(NetworkDevice::Auto);
    let (_, auto_stats) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    let real_gpu = auto_stats.network_device.contains("DiscreteGpu")
        || auto_stats.network_device.contains("IntegratedGpu");
    assert!(
        auto_stats.network_device == "cpu" || real_gpu,
        "{}",
        auto_stats.network_device
    );
}

/// The device choice reads `auto`, `cpu` and `gpu`, and nothing else.
#[test]
fn network_device_names_parse() {
    for d in [NetworkDevice::Auto, NetworkDevice::Cpu, NetworkDevice::Gpu] {
        assert_eq!(NetworkDevice::parse(d.name()), Some(d));
    }
    assert_eq!(NetworkDevice::parse(" GPU "), Some(NetworkDevice::Gpu));
    assert_eq!(NetworkDevice::parse("cuda"), None);
}
