//! The learned fit: the tensor twin of the measurement model, the fused encoder
//! twin, range-safe heads, model files (versions, variants, damage), exact
//! resume, and inference on a small simulated material.

use crate::common;

use burn::tensor::{Device, Tensor, TensorData};
use svbrdf_inspector::learned::file::{
    MODEL_FORMAT_VERSION, ModelHeader, load_model_bytes, parse_header, save_model,
};
use svbrdf_inspector::learned::infer::EncoderWeights;
use svbrdf_inspector::learned::net::{
    Heads, Net, NetConfig, RenderInputs, Variant, heads, reflectance_factor,
};
use svbrdf_inspector::learned::tokens::TOKEN_FEATURES;
use svbrdf_inspector::model::Vec3;
use svbrdf_inspector::model::frame::LocalFrame;
use svbrdf_inspector::model::measurement::Surface;
use svbrdf_inspector::model::ward::WardParams;
use svbrdf_inspector::sim::rng::Rng;

fn t4(v: Vec<f32>, shape: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::<4>::from_data(TensorData::new(v, shape), device)
}

fn unit(rng: &mut Rng, min_z: f32) -> Vec3 {
    loop {
        let d = Vec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(min_z, 1.0),
        );
        if d.dot(d) <= 1.0 && d.dot(d) > 0.05 {
            return d.normalize();
        }
    }
}

/// The differentiable measurement model used by the rendering loss agrees with
/// `Surface::reflectance_factor` on random pixels, directions and parameters
/// (relative 1e-3, absolute 1e-5), grazing and below-horizon cases included.
#[test]
fn tensor_measurement_model_matches_rust() {
    let device = Device::flex();
    let mut rng = Rng::new(42);
    let (pixels, k) = (64usize, 24usize);
    let mut diffuse = vec![0.0; 3 * pixels];
    let mut spec = vec![0.0; 3 * pixels];
    let mut f0 = vec![0.0; pixels];
    let mut ls = vec![0.0; 2 * pixels];
    let mut normal = vec![0.0; 3 * pixels];
    let mut rot = vec![0.0; 2 * pixels];
    let mut tangent = vec![0.0; 3 * pixels];
    let mut surfaces = Vec::new();
    for i in 0..pixels {
        let a_d = [
            rng.range(0.0, 1.0),
            rng.range(0.0, 1.0),
            rng.range(0.0, 1.0),
        ];
        let f = rng.range(0.02, 0.98);
        let s = [
            rng.range(0.0, 1.0),
            rng.range(0.0, 1.0),
            rng.range(0.0, 1.0),
        ];
        let sx = rng.range(0.03, 0.8);
        let sy = rng.range(0.03, 0.8);
        let n = unit(&mut rng, 0.5);
        let alpha = rng.range(-1.5, 1.5);
        let tg = Vec3::new(1.0, 0.0, rng.range(-0.5, 0.5)).normalize();
        for c in 0..3 {
            diffuse[c * pixels + i] = a_d[c];
            spec[c * pixels + i] = s[c];
        }
        f0[i] = f;
        ls[i] = sx.ln();
        ls[pixels + i] = sy.ln();
        normal[i] = n.x;
        normal[pixels + i] = n.y;
        normal[2 * pixels + i] = n.z;
        rot[i] = (2.0 * alpha).cos();
        rot[pixels + i] = (2.0 * alpha).sin();
        tangent[i] = tg.x;
        tangent[pixels + i] = tg.y;
        tangent[2 * pixels + i] = tg.z;
        surfaces.push(Surface {
            brdf: WardParams {
                diffuse: a_d,
                specular: [s[0] / f, s[1] / f, s[2] / f],
                f0: f,
                sigma_x: sx,
                sigma_y: sy,
            },
            frame: LocalFrame::new(tg, n, alpha),
        });
    }
    let shape = |c| [1, c, 1, pixels];
    let p = Heads {
        diffuse: t4(diffuse, shape(3), &device),
        spec_f0: t4(spec, shape(3), &device),
        f0: t4(f0, shape(1), &device),
        log_sigma: t4(ls, shape(2), &device),
        normal: t4(normal, shape(3), &device),
        rot: t4(rot, shape(2), &device),
    };
    let mut dirs = vec![vec![0.0; k * pixels]; 6];
    let mut expected = vec![[0.0f32; 3]; k * pixels];
    for j in 0..k {
        for (i, surface) in surfaces.iter().enumerate() {
            // Some directions below the horizon of the shading normal.
            let l = unit(&mut rng, if j % 6 == 0 { 0.001 } else { 0.05 });
            let v = unit(&mut rng, 0.05);
            let q = j * pixels + i;
            for (c, x) in [l.x, l.y, l.z, v.x, v.y, v.z].into_iter().enumerate() {
                dirs[c][q] = x;
            }
            expected[q] = surface.reflectance_factor(l, v);
        }
    }
    let ks = [1, k, 1, pixels];
    let d = |c: usize| t4(dirs[c].clone(), ks, &device);
    let zero = || Tensor::<4>::zeros(ks, &device);
    let r = RenderInputs {
        l: [d(0), d(1), d(2)],
        v: [d(3), d(4), d(5)],
        target: [zero(), zero(), zero()],
        weights: [zero(), zero(), zero()],
        colour: zero(),
        confidence: zero(),
        tangent: t4(tangent, shape(3), &device),
    };
    let m = reflectance_factor(&p, &r);
    let mut worst = 0.0f32;
    for (c, mc) in m.into_iter().enumerate() {
        let got = mc.into_data().try_to_vec::<f32>().unwrap();
        for (q, g) in got.iter().enumerate() {
            let e = expected[q][c];
            let err = (g - e).abs();
            assert!(
                err <= 1e-5 + 1e-3 * e.abs(),
                "token {q} channel {c}: tensor {g} vs Rust {e}"
            );
            worst = worst.max(err / e.abs().max(1e-3));
        }
    }
    println!("tensor vs Rust measurement model: worst relative difference {worst:.2e}");
}

/// The heads keep every parameter inside docs/model.md#parameter-maps's ranges, even for extreme
/// raw outputs.
#[test]
fn heads_respect_ranges() {
    let device = Device::flex();
    let mut rng = Rng::new(3);
    let n = 500;
    let raw: Vec<f32> = (0..13 * n).map(|_| rng.range(-60.0, 60.0)).collect();
    let h = heads(&t4(raw, [1, 13, 1, n], &device));
    let v = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
    let (d, s, f, ls, nn, rot) = (
        v(h.diffuse),
        v(h.spec_f0),
        v(h.f0),
        v(h.log_sigma),
        v(h.normal),
        v(h.rot),
    );
    assert!(d.iter().chain(&s).all(|x| (0.0..=1.0).contains(x)));
    assert!(f.iter().all(|x| *x > 0.0 && *x < 1.0));
    assert!(ls.iter().all(|x| x.exp() >= 0.0099 && x.exp() <= 1.0001));
    for i in 0..n {
        let len = (nn[i].powi(2) + nn[n + i].powi(2) + nn[2 * n + i].powi(2)).sqrt();
        assert!((len - 1.0).abs() < 1e-4 && nn[2 * n + i] > 0.0);
        let r = (rot[i].powi(2) + rot[n + i].powi(2)).sqrt();
        assert!(r <= 1.0 + 1e-4);
    }
}

/// The fused CPU encoder used for inference equals the network's tensor encoder.
#[test]
fn fused_encoder_matches_tensor_encoder() {
    let device = Device::flex();
    let config = NetConfig::standard(Variant::Patch);
    let net = Net::seeded(&config, &device, 5);
    let mut rng = Rng::new(9);
    let (k, pixels) = (37usize, 6usize);
    let tokens: Vec<f32> = (0..k * pixels * TOKEN_FEATURES)
        .map(|_| rng.range(-2.0, 2.0))
        .collect();
    let mask: Vec<f32> = (0..k * pixels)
        .map(|i| if i % 5 == 3 { 0.0 } else { 1.0 })
        .collect();
    let pooled = net.encode(
        Tensor::<5>::from_data(
            TensorData::new(tokens.clone(), [1, k, 1, pixels, TOKEN_FEATURES]),
            &device,
        ),
        t4(mask.clone(), [1, k, 1, pixels], &device),
    );
    let c = config.pooled();
    let got = pooled.into_data().try_to_vec::<f32>().unwrap(); // [1, c, 1, pixels]
    let enc = EncoderWeights::of(&net);
    for px in 0..pixels {
        let toks: Vec<[f32; TOKEN_FEATURES]> = (0..k)
            .filter(|j| mask[j * pixels + px] > 0.0)
            .map(|j| std::array::from_fn(|f| tokens[(j * pixels + px) * TOKEN_FEATURES + f]))
            .collect();
        let mut out = vec![0.0; c];
        enc.pool(toks.iter(), k, &mut out);
        for ch in 0..c {
            let g = got[ch * pixels + px];
            assert!(
                (g - out[ch]).abs() < 1e-4,
                "pixel {px} channel {ch}: tensor {g} vs fused {}",
                out[ch]
            );
        }
    }
}

/// Replaces the first occurrence of `from` by `to` (same length).
fn replace(bytes: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    assert_eq!(from.len(), to.len());
    let at = bytes
        .windows(from.len())
        .position(|w| w == from)
        .expect("pattern present");
    let mut out = bytes.to_vec();
    out[at..at + to.len()].copy_from_slice(to);
    out
}

fn header(variant: Variant) -> ModelHeader {
    ModelHeader {
        format_version: MODEL_FORMAT_VERSION,
        config: NetConfig::standard(variant),
        training_tokens: (48, 488),
        training: serde_json::Value::Null,
    }
}

/// A model file round-trips; other versions, variants, damaged and truncated
/// files give typed errors naming the file and both versions.
#[test]
fn model_files_round_trip_and_refuse_bad_ones() {
    let device = Device::flex();
    let dir = common::TempDir::new("model-file");
    let path = dir.path().join("m.svbrdfnet");
    let net = Net::seeded(&NetConfig::standard(Variant::Pixel), &device, 6);
    let w0 = net
        .encoder
        .weight
        .val()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    save_model(&path, net, &header(Variant::Pixel)).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let (back, h) = load_model_bytes(&path, &bytes, Some(Variant::Pixel), &device).unwrap();
    assert_eq!(h, header(Variant::Pixel));
    assert_eq!(
        back.encoder
            .weight
            .val()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap(),
        w0
    );

    let err = load_model_bytes(&path, &bytes, Some(Variant::Patch), &device)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("m.svbrdfnet") && err.contains("pixel") && err.contains("patch"),
        "{err}"
    );

    let err = parse_header(
        &path,
        &replace(
            &bytes,
            format!("\"format_version\": {MODEL_FORMAT_VERSION}").as_bytes(),
            b"\"format_version\": 7",
        ),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("format version")
            && err.contains("\"7\"")
            && err.contains(&format!("reads {MODEL_FORMAT_VERSION}")),
        "{err}"
    );

    let err = parse_header(
        &path,
        &replace(&bytes, b"\"variant\": \"pixel\"", b"\"variant\": \"unet9\""),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("unet9") && err.contains("patch, pixel"),
        "{err}"
    );

    for cut in [0, 5, 20, bytes.len() / 2, bytes.len() - 3] {
        let err = load_model_bytes(&path, &bytes[..cut], None, &device);
        assert!(err.is_err(), "truncated at {cut} bytes was accepted");
        assert!(err.unwrap_err().to_string().contains("m.svbrdfnet"));
    }
}

fn tiny_settings(
    variant: Variant,
    steps: usize,
) -> svbrdf_inspector::learned::train::TrainSettings {
    svbrdf_inspector::learned::train::TrainSettings {
        variant,
        steps,
        seed: 11,
        patch: 8,
        tokens: (16, 48),
        token_budget: 8 * 8 * 48 * 2,
        checkpoint_every: 1,
        ..Default::default()
    }
}

fn encoder_weights(path: &std::path::Path) -> Vec<f32> {
    let (net, _) =
        svbrdf_inspector::learned::file::load_model(path, None, &Device::flex()).unwrap();
    net.encoder
        .weight
        .val()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap()
}

/// Training runs, writes a model and checkpoints, and a run stopped after two
/// steps and resumed from its checkpoint ends with exactly the weights of an
/// uninterrupted run.
///
/// Both runs use one thread: burn's parallel reductions sum in an order that
/// depends on scheduling, and Adam's first steps (about lr times the sign of
/// each gradient component) turn last-bit differences of tiny gradients into
/// visible ones. With the arithmetic fixed, resuming must be bit-exact.
#[test]
fn training_resumes_exactly() {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(training_resumes_exactly_on_this_thread);
}

fn training_resumes_exactly_on_this_thread() {
    use svbrdf_inspector::learned::train::{load_set, train};
    let dir = common::TempDir::new("train");
    common::simulate(&dir.path().join("set"), 2, 16, 5, 0.01, false);
    let data = load_set(&dir.path().join("set"), "ground-truth", &mut |_, _| {}).unwrap();
    assert_eq!(data.len(), 2);
    let set = dir.path().join("set");
    let straight = dir.path().join("straight.svbrdfnet");
    let s = tiny_settings(Variant::Patch, 4);
    let state = train(
        &set,
        &data,
        &s,
        &straight,
        &dir.path().join("a.ckpt"),
        None,
        &mut |_, _, lp, lr, _| {
            assert!(lp.is_finite() && lr.is_finite());
            true
        },
    )
    .unwrap();
    assert_eq!(state.step, 4);
    // Stop after two steps (the progress callback says stop), then resume.
    let resumed = dir.path().join("resumed.svbrdfnet");
    let ckpt = dir.path().join("b.ckpt");
    let err = train(
        &set,
        &data,
        &s,
        &resumed,
        &ckpt,
        None,
        &mut |step, _, _, _, _| step < 2,
    )
    .unwrap_err();
    assert!(err.to_string().contains("cancelled"), "{err}");
    assert!(
        !resumed.exists(),
        "a stopped run must not write the final model"
    );
    let state = train(
        &set,
        &data,
        &s,
        &resumed,
        &ckpt,
        Some(&ckpt),
        &mut |_, _, _, _, _| true,
    )
    .unwrap();
    assert_eq!(state.step, 4);
    assert_eq!(encoder_weights(&straight), encoder_weights(&resumed));
    // Resuming with another variant is refused with both named.
    let err = train(
        &set,
        &data,
        &tiny_settings(Variant::Pixel, 4),
        &resumed,
        &ckpt,
        Some(&ckpt),
        &mut |_, _, _, _, _| true,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("patch") && err.contains("pixel"), "{err}");
}

/// With fresh materials (one of the pool replaced by a newly simulated one
/// every few steps) a run stopped and resumed still ends with exactly the
/// weights of an uninterrupted run (the resumed run rebuilds its pool), and
/// the fresh materials change what is learned.
#[test]
fn training_with_fresh_materials_resumes_exactly() {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| {
            use svbrdf_inspector::learned::train::{load_set, train};
            let dir = common::TempDir::new("train-fresh");
            let set = dir.path().join("set");
            common::simulate(&set, 2, 16, 5, 0.01, false);
            let data = load_set(&set, "ground-truth", &mut |_, _| {}).unwrap();
            let s = svbrdf_inspector::learned::train::TrainSettings {
                fresh_every: 2,
                ..tiny_settings(Variant::Patch, 7)
            };
            let run = |name: &str,
                       s: &svbrdf_inspector::learned::train::TrainSettings,
                       stop: usize| {
                let out = dir.path().join(format!("{name}.svbrdfnet"));
                let ckpt = dir.path().join(format!("{name}.ckpt"));
                if stop < s.steps {
                    let err = train(
                        &set,
                        &data,
                        s,
                        &out,
                        &ckpt,
                        None,
                        &mut |step, _, _, _, _| step < stop,
                    )
                    .unwrap_err();
                    assert!(err.to_string().contains("cancelled"), "{err}");
                    train(
                        &set,
                        &data,
                        s,
                        &out,
                        &ckpt,
                        Some(&ckpt),
                        &mut |_, _, _, _, _| true,
                    )
                    .unwrap();
                } else {
                    train(&set, &data, s, &out, &ckpt, None, &mut |_, _, _, _, _| true).unwrap();
                }
                (out, ckpt)
            };
            let (straight, ckpt) = run("straight", &s, 7);
            // Replacements at steps 2, 4 and 6 went into slots 0, 1, 0.
            assert!(ckpt.join("fresh/slot000").is_dir());
            assert!(ckpt.join("fresh/slot001").is_dir());
            // Stopped after step 5 (slot 0 holds step 2's material, slot 1
            // step 4's), resumed to 7.
            let (resumed, _) = run("resumed", &s, 5);
            assert_eq!(encoder_weights(&straight), encoder_weights(&resumed));
            let plain = svbrdf_inspector::learned::train::TrainSettings {
                fresh_every: 0,
                ..s.clone()
            };
            let (without, _) = run("without", &plain, 7);
            assert_ne!(encoder_weights(&straight), encoder_weights(&without));
        });
}

/// A fine-tune starts from a model's weights (a file, or a shipped model by
/// name): one step moves them a little; a model of the other variant is
/// refused with both named.
#[test]
fn training_fine_tunes_from_a_model() {
    use svbrdf_inspector::learned::train::{TrainSettings, load_set, train};
    let dir = common::TempDir::new("train-init");
    let set = dir.path().join("set");
    common::simulate(&set, 1, 16, 5, 0.01, false);
    let data = load_set(&set, "ground-truth", &mut |_, _| {}).unwrap();
    let shipped = dir.path().join("shipped.svbrdfnet");
    std::fs::write(&shipped, svbrdf_inspector::learned::infer::SHIPPED_PATCH).unwrap();
    let tuned = dir.path().join("tuned.svbrdfnet");
    for init in [shipped.clone(), std::path::PathBuf::from("patch")] {
        let s = TrainSettings {
            init_model: Some(init),
            ..tiny_settings(Variant::Patch, 1)
        };
        train(
            &set,
            &data,
            &s,
            &tuned,
            &dir.path().join("t.ckpt"),
            None,
            &mut |_, _, _, _, _| true,
        )
        .unwrap();
        let (a, b) = (encoder_weights(&shipped), encoder_weights(&tuned));
        let moved = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        // Adam's first step moves each weight by about the learning rate.
        assert!(moved > 0.0 && moved < 0.01, "{moved}");
    }
    let s = TrainSettings {
        init_model: Some(shipped),
        ..tiny_settings(Variant::Pixel, 1)
    };
    let err = train(
        &set,
        &data,
        &s,
        &tuned,
        &dir.path().join("u.ckpt"),
        None,
        &mut |_, _, _, _, _| true,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("patch") && err.contains("pixel"), "{err}");
}

/// Inference on a whole material: maps in range, fully masked pixels marked
/// invalid (not NaN), identical results for any tile size (no seams), and a
/// coverage warning for a material with far fewer observations than training.
#[test]
fn inference_covers_material_and_marks_empty_pixels() {
    use svbrdf_inspector::learned::infer::{
        CNN_SHARE_PERCENT, ENCODER_ROW, LearnedModel, REFINE_ROW, fit_learned_tiled,
    };
    use svbrdf_inspector::learned::tokens::TokenSource;
    let dir = common::TempDir::new("infer");
    // Every observation of pixel (3, 5) masked.
    let m = common::material_with_an_empty_pixel(dir.path(), 40, 8);
    let device = Device::flex();
    let config = NetConfig::standard(Variant::Patch);
    let net = Net::seeded(&config, &device, 5);
    let model = LearnedModel::from_net(net, config, (48, 488));
    let src = TokenSource::new(&m);
    let (maps, stats) = fit_learned_tiled(&src, &model, 40, &mut |_, _| true).unwrap();
    assert_eq!((maps.width, maps.height), (40, 40));
    assert_eq!(maps.check(), Ok(()));
    let validity = maps
        .validity
        .as_ref()
        .expect("an empty pixel makes a validity map");
    assert_eq!(validity[5 * 40 + 3], 0.0);
    assert_eq!(validity.iter().filter(|&&v| v == 0.0).count(), 1);
    assert_eq!(stats.empty_pixels, 1);
    assert!(stats.mean_tokens > 400.0, "{}", stats.mean_tokens);
    assert!(stats.warning.is_none());
    // Small tiles (several per axis, halos clipped at borders) give the same
    // maps; progress over the three phases never goes back and ends at its
    // total, the refinement holding most of it (it takes most of the time).
    let mut seen: Vec<(usize, usize)> = Vec::new();
    let (tiled, _) = fit_learned_tiled(&src, &model, 12, &mut |d, n| {
        seen.push((d, n));
        true
    })
    .unwrap();
    let total = seen[0].1;
    assert!(seen.iter().all(|&(_, n)| n == total));
    assert!(seen.windows(2).all(|p| p[0].0 <= p[1].0), "{seen:?}");
    assert_eq!(seen.last().unwrap().0, total);
    assert_eq!(
        total,
        40 * ENCODER_ROW + 40 * ENCODER_ROW * CNN_SHARE_PERCENT / 100 + 40 * REFINE_ROW
    );
    for i in 0..40 * 40 {
        for c in 0..3 {
            assert!(
                (tiled.diffuse[i][c] - maps.diffuse[i][c]).abs() < 1e-4,
                "pixel {i}"
            );
        }
        assert!((tiled.sigma[i][0] - maps.sigma[i][0]).abs() < 1e-4 * maps.sigma[i][0].max(1.0));
    }
    // Cancel stops it with a typed error.
    let err = fit_learned_tiled(&src, &model, 40, &mut |_, _| false).unwrap_err();
    assert!(err.to_string().contains("cancelled"));
    // A model trained on many more observations warns.
    let picky = LearnedModel::from_net(
        Net::seeded(&NetConfig::standard(Variant::Patch), &device, 7),
        NetConfig::standard(Variant::Patch),
        (2000, 4000),
    );
    let (_, stats) = fit_learned_tiled(&src, &picky, 40, &mut |_, _| true).unwrap();
    assert!(
        stats
            .warning
            .as_deref()
            .is_some_and(|w| w.contains("far outside")),
        "{:?}",
        stats.warning
    );
}

/// A directional-light capture feeds the same network: its tokens hold the
/// scanner's reflectance factor (`pi f (n . l) / (z . l)`), and a learned fit of it
/// gives in-range maps.
#[test]
fn directional_captures_give_scanner_equivalent_tokens() {
    use svbrdf_inspector::io::directional::DirectionalCapture;
    use svbrdf_inspector::learned::infer::{LearnedModel, fit_learned};
    use svbrdf_inspector::learned::tokens::TokenSource;
    let t = common::TempDir::new("learned-dir");
    let (w, h) = (6usize, 5usize);
    let truth = common::directional_truth;
    common::write_directional_capture(t.path(), w, h, &truth);
    let cap = DirectionalCapture::read(t.path(), &mut |_| true).unwrap();
    let src = TokenSource::directional(&cap);
    assert_eq!(src.images.len(), cap.light_dirs.len());
    for (k, &l) in cap.light_dirs.iter().enumerate() {
        let tok = src.token(k, 2, 3).expect("unmasked");
        let expected = truth(2, 3).reflectance_factor(l, Vec3::Z);
        for (c, (&got, &want)) in tok.target.iter().zip(&expected).enumerate() {
            // 16-bit quantisation of pi f (n . l) / 2, divided by z . l.
            assert!(
                (got - want).abs() <= 2e-4 / l.z + 1e-3 * want,
                "light {k} channel {c}: token {got} vs model {want}"
            );
        }
        assert_eq!(tok.v, Vec3::Z);
    }
    let device = Device::flex();
    let config = NetConfig::standard(Variant::Patch);
    let model = LearnedModel::from_net(Net::seeded(&config, &device, 5), config, (20, 488));
    let (maps, stats) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    assert_eq!((maps.width, maps.height), (w, h));
    assert_eq!(maps.check(), Ok(()));
    assert_eq!(stats.mean_tokens, cap.light_dirs.len() as f64);
}

/// The analytic per-pixel inputs recover a Lambertian pixel exactly: RGB albedo
/// and normal from the darker 60 % of its tokens, also with highlights mixed in.
#[test]
fn lambertian_inputs_recover_a_lambertian_pixel() {
    use svbrdf_inspector::learned::tokens::{PixelToken, pixel_inputs, token_features};
    use svbrdf_inspector::model::measurement::LUMINANCE_WEIGHTS;
    let surface = Surface {
        brdf: WardParams {
            diffuse: [0.6, 0.4, 0.2],
            specular: [0.0; 3],
            f0: 0.04,
            sigma_x: 0.2,
            sigma_y: 0.2,
        },
        frame: LocalFrame::flat(Vec3::new(0.2, -0.1, 1.0).normalize(), 0.0),
    };
    let mut rng = Rng::new(77);
    let mut tokens = Vec::new();
    for k in 0..120 {
        let l = unit(&mut rng, 0.3);
        let v = Vec3::Z;
        let mut m = surface.reflectance_factor(l, v);
        if k % 10 == 0 {
            // A highlight the darker-60 % rule must ignore.
            m = [m[0] + 3.0, m[1] + 3.0, m[2] + 3.0];
        }
        let colour = k % 2 == 0;
        let y = LUMINANCE_WEIGHTS
            .iter()
            .zip(&m)
            .map(|(w, x)| w * x)
            .sum::<f32>();
        tokens.push(PixelToken {
            features: token_features(y, colour.then_some(m), l, v),
            l,
            v,
            target: if colour { m } else { [y, 0.0, 0.0] },
            weights: LUMINANCE_WEIGHTS,
            colour,
        });
    }
    let x = pixel_inputs([0.1, -0.2], Vec3::new(1.0, 0.0, 0.0), &tokens);
    assert_eq!(&x[..2], &[0.1, -0.2]);
    for c in 0..3 {
        assert!(
            (x[2 + c] - surface.brdf.diffuse[c]).abs() < 2e-3,
            "albedo {c}: {}",
            x[2 + c]
        );
    }
    assert!(
        (x[5] - surface.frame.n.x).abs() < 2e-3 && (x[6] - surface.frame.n.y).abs() < 2e-3,
        "{x:?}"
    );
    // No tokens: defined, finite values.
    assert!(
        pixel_inputs([0.0, 0.0], Vec3::new(1.0, 0.0, 0.0), &[])
            .iter()
            .all(|v| v.is_finite())
    );
}

/// The closed-form lobe estimate recovers an anisotropic Ward lobe from clean
/// tokens: widths, angle (sx <= sy, so the narrow axis), a_s F0, and the centre
/// where the normal it is given is off.
#[test]
fn lobe_estimate_recovers_an_anisotropic_lobe() {
    use svbrdf_inspector::learned::tokens::{PixelToken, lobe_estimate, token_features};
    use svbrdf_inspector::model::measurement::LUMINANCE_WEIGHTS;
    let tangent = Vec3::new(1.0, 0.0, 0.1).normalize();
    for (sx, sy, alpha, tilt) in [
        (0.08f32, 0.3f32, 0.4f32, 0.0f32),
        (0.12, 0.12, 0.0, 0.0),
        (0.1, 0.45, -1.2, 0.03),
    ] {
        let n_true = Vec3::new(0.15, -0.1, 1.0).normalize();
        let f0 = 0.9;
        let surface = Surface {
            brdf: WardParams {
                diffuse: [0.3; 3],
                specular: [0.5; 3],
                f0,
                sigma_x: sx,
                sigma_y: sy,
            },
            frame: LocalFrame::new(tangent, n_true, alpha),
        };
        let mut rng = Rng::new(5);
        let tokens: Vec<PixelToken> = (0..800)
            .map(|_| {
                let (l, v) = (unit(&mut rng, 0.2), unit(&mut rng, 0.3));
                let m = surface.reflectance_factor(l, v);
                let y = LUMINANCE_WEIGHTS.iter().zip(&m).map(|(w, x)| w * x).sum();
                PixelToken {
                    features: token_features(y, None, l, v),
                    l,
                    v,
                    target: [y, 0.0, 0.0],
                    weights: LUMINANCE_WEIGHTS,
                    colour: false,
                }
            })
            .collect();
        // The estimate is told a normal `tilt` off in x.
        let n_told = (n_true + Vec3::new(tilt, 0.0, 0.0)).normalize();
        let e = lobe_estimate(&tokens, 0.3, n_told, tangent);
        assert_eq!(e[7], 1.0, "{e:?}");
        let (ex, ey) = (e[1].exp(), e[2].exp());
        assert!((ex / sx - 1.0).abs() < 0.1, "sx {ex} vs {sx}: {e:?}");
        assert!((ey / sy - 1.0).abs() < 0.1, "sy {ey} vs {sy}: {e:?}");
        if sx != sy {
            let d = (e[4].atan2(e[3]) - 2.0 * alpha).sin().abs();
            assert!(d < 0.1, "2 alpha {} vs {}", e[4].atan2(e[3]), 2.0 * alpha);
        }
        let spec = e[0].exp();
        assert!(
            (spec / (0.5 * f0) - 1.0).abs() < 0.15,
            "a_s F0 {spec}: {e:?}"
        );
        if tilt != 0.0 {
            assert!(e[5].abs() > 0.5 * tilt, "centre {e:?}");
        }
    }
}

/// Solving the albedos from the measurements given the network's lobe and
/// normal brings the re-renderings closer to the measurements than the
/// network's own albedo heads, searching the lobe's size, aspect and angle
/// first closer still (neither moves the normal), and polishing normal, F0 and
/// lobe by LM on a subset of the observations (the default) closer again.
#[test]
fn solved_albedos_fit_the_measurements_better() {
    use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
    use svbrdf_inspector::learned::infer::{LearnedModel, Refinement, fit_learned};
    use svbrdf_inspector::learned::tokens::TokenSource;
    use svbrdf_inspector::metrics::compare_stacks;
    let dir = common::TempDir::new("albedo-solve");
    let dirs = common::simulate(dir.path(), 1, 24, 12, 0.01, false);
    let m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let src = TokenSource::new(&m);
    let mut model = LearnedModel::shipped(Variant::Patch).unwrap();
    assert!(model.solve_albedos && model.refinement == Refinement::default());
    let (polished, stats) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    assert!(stats.albedo_seconds > 0.0);
    assert!(stats.polish_iterations > 1.0, "{stats:?}");
    model.refinement.polish_iterations = 0;
    let (searched, _) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    model.refinement = Refinement::ALBEDOS_ONLY;
    let (solved, _) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    model.solve_albedos = false;
    let (network, stats) = fit_learned(&src, &model, &mut |_, _| true).unwrap();
    assert_eq!(stats.albedo_seconds, 0.0);
    assert_eq!(solved.check(), Ok(()));
    assert_eq!(searched.check(), Ok(()));
    assert_eq!(polished.check(), Ok(()));
    // The albedo solve changes only the albedos; the search also the lobe;
    // the polish also the normal and F0.
    assert_eq!(solved.sigma, network.sigma);
    assert_eq!(solved.normal, network.normal);
    assert_ne!(searched.sigma, network.sigma);
    assert_eq!(searched.normal, network.normal);
    assert_eq!(searched.f0, network.f0);
    assert_ne!(polished.normal, network.normal);
    assert_ne!(polished.f0, network.f0);
    let mad = |f| {
        compare_stacks(&m, Some(f), None, &|_| true)
            .unwrap()
            .measured_reference
            .unwrap()
            .mad(1.0)
    };
    let (p, a, b, c) = (mad(&polished), mad(&searched), mad(&solved), mad(&network));
    println!(
        "MAD to the measurements: polished {p:.5}, lobe searched {a:.5}, albedos solved {b:.5}, network albedos {c:.5}"
    );
    assert!(b < 0.97 * c, "{b} vs {c}");
    assert!(a < 0.97 * b, "{a} vs {b}");
    assert!(p < 0.9 * a, "{p} vs {a}");
}

/// The CPU's inference CNN (channels-last, fused multiply-adds) plus the
/// prior equals burn's forward pass on the same tile within 1e-4 + 1e-4 |v|
/// (the sums run in another order), for the shipped patch and pixel models.
#[test]
fn cpu_inference_cnn_agrees_with_burn() {
    use svbrdf_inspector::learned::infer::{CpuCnn, LearnedModel};
    for variant in [Variant::Patch, Variant::Pixel] {
        let model = LearnedModel::shipped(variant).unwrap();
        let cnn = CpuCnn::new(&model.net).expect("the shipped width");
        let (w, h) = (21usize, 18usize);
        let pairs = common::cnn_against_burn(&model, (w, h), |input| cnn.forward(input, w, h));
        for (i, (g, e)) in pairs.into_iter().enumerate() {
            assert!(
                (g - e).abs() <= 1e-4 + 1e-4 * e.abs(),
                "{variant:?} output {i}: cpu pass {g} burn {e}"
            );
        }
    }
}
