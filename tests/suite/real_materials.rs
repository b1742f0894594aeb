//! Fits outside the closed loop (issue 15, first part): steep geometry in the
//! directional-capture layout, clipped highlights, captures with few
//! observations, and the normal evaluation against ground truth. Tiny versions
//! of the goals, so that a regression fails CI.

use crate::common::TempDir;
use std::path::Path;
use svbrdf_inspector::fit::observations::DirectionalSource;
use svbrdf_inspector::fit::reference::{CONSTRAINED_VALIDITY, ReferenceSettings, fit_source};
use svbrdf_inspector::io::FormatError;
use svbrdf_inspector::io::directional::DirectionalCapture;
use svbrdf_inspector::metrics::{NormalErrors, normal_errors};
use svbrdf_inspector::sim::capture::{CaptureSpec, ground_truth, write_capture};

fn fit_sphere(dir: &Path, spec: &CaptureSpec) -> (NormalErrors, DirectionalCapture, Vec<f32>) {
    write_capture(dir, spec).unwrap();
    let cap = DirectionalCapture::read(dir, &mut |_| true).unwrap();
    let (maps, _) = fit_source(
        &DirectionalSource::new(&cap),
        None,
        &ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .unwrap();
    let truth = ground_truth(spec);
    let e = normal_errors(
        &truth.normal,
        &maps.normal,
        &cap.mask,
        maps.validity.as_deref(),
    );
    let validity = maps
        .validity
        .unwrap_or_else(|| vec![1.0; maps.width * maps.height]);
    (e, cap, validity)
}

fn band(e: &NormalErrors, k: usize) -> f64 {
    e.bands[k].mean_deg.unwrap_or(0.0)
}

#[test]
fn a_sphere_under_96_lights_gives_every_normal_up_to_the_rim() {
    let t = TempDir::new("sphere");
    let spec = CaptureSpec {
        size: 40,
        ..CaptureSpec::default()
    };
    let (e, cap, _) = fit_sphere(t.path(), &spec);
    println!("sphere, Ward truth, 96 lights: {e:?}");
    assert!(e.bands[3].pixels >= 20, "too few rim pixels: {e:?}");
    // Goals: < 1 degree up to zenith 75, < 3 degrees at 75-85 (before: 2.0 and
    // 20.9 degrees, the rim stuck near n_z = 0.96).
    for k in 0..3 {
        assert!(band(&e, k) < 1.0, "band {k}: {e:?}");
    }
    assert!(band(&e, 3) < 3.0, "rim: {e:?}");
    assert_eq!(e.invalid, 0);
    // The highlights of the strongest lights clip and are dropped, not fitted.
    assert!(cap.clipped == 0 || e.all.mean_deg.unwrap() < 1.0);
}

#[test]
fn a_ggx_sphere_keeps_its_normals() {
    let t = TempDir::new("sphere-ggx");
    let spec = CaptureSpec {
        size: 32,
        brdf: svbrdf_inspector::sim::truth::TruthBrdf::named("ggx").unwrap(),
        ..CaptureSpec::default()
    };
    let (e, _, _) = fit_sphere(t.path(), &spec);
    println!("sphere, GGX truth: {e:?}");
    // Goal: < 2 degrees up to zenith 75 with a truth that is not the model.
    for k in 0..3 {
        assert!(band(&e, k) < 2.0, "band {k}: {e:?}");
    }
}

#[test]
fn clipped_highlights_are_lower_bounds_not_values() {
    let t = TempDir::new("clipped");
    // Four times the exposure: every highlight and the brightest diffuse
    // values clip at the sensor's maximum.
    let spec = CaptureSpec {
        size: 32,
        exposure: 2.0,
        ..CaptureSpec::default()
    };
    let (e, cap, _) = fit_sphere(t.path(), &spec);
    println!("clipped: {} samples; {e:?}", cap.clipped);
    assert!(cap.clipped > 1000, "{} clipped", cap.clipped);
    // Every sample at the sensor's maximum (read from the PNGs here) is no
    // value, and only those: each is a lower bound at the sensor's maximum
    // over its light's intensity.
    let mut saturated = 0;
    for (k, name) in cap.image_names.iter().enumerate() {
        let dec = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(t.path().join(name)).unwrap(),
        ));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0u8; r.output_buffer_size().unwrap()];
        r.next_frame(&mut buf).unwrap();
        for row in 0..cap.height {
            for col in 0..cap.width {
                for c in 0..3 {
                    let at = ((row * cap.width + col) * 3 + c) * 2;
                    let raw = u16::from_be_bytes([buf[at], buf[at + 1]]);
                    let stored = cap.rgb.get(3 * k + c, col, row);
                    let valid = svbrdf_inspector::io::observations::is_valid(stored);
                    let inside = cap.mask[row * cap.width + col];
                    let bound = cap.rgb_clipped.level(3 * k + c, col, row);
                    if inside && raw == u16::MAX {
                        saturated += 1;
                        assert!(!valid, "image {k} ({col}, {row}) clipped but kept");
                        let want = 1.0 / cap.intensities[k][c];
                        assert!(
                            bound.is_some_and(|b| (b - want).abs() < 1e-5 * want),
                            "image {k} ({col}, {row}): bound {bound:?}, want {want}"
                        );
                    } else if inside {
                        assert!(valid && bound.is_none(), "image {k} ({col}, {row}) dropped");
                    }
                }
            }
        }
    }
    assert_eq!(saturated, cap.clipped);
    assert_eq!(cap.rgb_clipped.count(), cap.clipped);
    for k in 0..3 {
        assert!(band(&e, k) < 1.0, "band {k}: {e:?}");
    }
}

#[test]
fn nine_observations_give_a_constrained_fit_and_two_an_error() {
    let t = TempDir::new("nine");
    let spec = CaptureSpec {
        size: 24,
        lights: 9,
        ..CaptureSpec::default()
    };
    let (e, cap, validity) = fit_sphere(&t.path().join("nine"), &spec);
    println!("9 lights: {e:?}");
    // Every pixel of the mask is fitted (constrained), none invalid.
    assert_eq!(e.invalid, 0);
    for (i, &m) in cap.mask.iter().enumerate() {
        let want = if m { CONSTRAINED_VALIDITY } else { 0.0 };
        assert_eq!(validity[i], want, "pixel {i}");
    }
    assert!(e.all.mean_deg.unwrap() < 1.0, "{e:?}");
    // Two lights: nothing can be fitted; the command says what it has and needs.
    let two = t.path().join("two");
    write_capture(
        &two,
        &CaptureSpec {
            size: 12,
            lights: 2,
            ..CaptureSpec::default()
        },
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_svbrdf-inspector"))
        .args(["fit", "--material"])
        .arg(&two)
        .arg("--out")
        .arg(two.join("fits/reference"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{text}");
    assert!(
        text.contains("any pixel has is 2") && text.contains("needs 12"),
        "{text}"
    );
    assert!(!two.join("fits/reference").exists());
}

#[test]
fn an_image_whose_light_did_not_fire_is_skipped_with_a_warning() {
    let t = TempDir::new("dark-light");
    let spec = CaptureSpec {
        size: 12,
        lights: 20,
        ..CaptureSpec::default()
    };
    write_capture(t.path(), &spec).unwrap();
    let p = t.path().join("light_intensities.txt");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[4] = "0 0 0".into();
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let cap = DirectionalCapture::read(t.path(), &mut |_| true).unwrap();
    assert_eq!(cap.warnings.len(), 1, "{:?}", cap.warnings);
    assert!(
        cap.warnings[0].contains("004.png") && cap.warnings[0].contains("line 5"),
        "{:?}",
        cap.warnings
    );
    for c in 0..3 {
        assert!(!svbrdf_inspector::io::observations::is_valid(cap.rgb.get(
            3 * 4 + c,
            6,
            6
        )));
    }
    // A negative intensity is still an error naming the file.
    lines[4] = "1 -1 1".into();
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let e = DirectionalCapture::read(t.path(), &mut |_| true).unwrap_err();
    assert!(e.to_string().contains("light_intensities.txt"), "{e}");
}

#[test]
fn normal_truth_of_another_size_or_with_nan_is_refused_naming_the_file() {
    use svbrdf_inspector::io::exr_io::{ChannelSpec, write_planes};
    let t = TempDir::new("normal-truth");
    let cap_dir = t.path().join("cap");
    std::fs::create_dir_all(&cap_dir).unwrap();
    let spec = CaptureSpec {
        size: 16,
        lights: 12,
        ..CaptureSpec::default()
    };
    write_capture(&cap_dir, &spec).unwrap();
    let gt = cap_dir.join("fits/ground-truth");
    // The ground truth against itself: zero error.
    let r =
        svbrdf_inspector::eval::evaluate_normals(&cap_dir, &gt, &gt.join("normal.exr")).unwrap();
    assert!(r.errors.all.mean_deg.unwrap() < 1e-3, "{r:?}");
    let xyz = [
        ChannelSpec::float("X"),
        ChannelSpec::float("Y"),
        ChannelSpec::float("Z"),
    ];
    let small = t.path().join("small.exr");
    write_planes(
        &small,
        8,
        8,
        &xyz,
        &[vec![0.0; 64], vec![0.0; 64], vec![1.0; 64]],
    )
    .unwrap();
    let e = svbrdf_inspector::eval::evaluate_normals(&cap_dir, &gt, &small).unwrap_err();
    assert!(
        matches!(&e, FormatError::SizeMismatch { .. }) && e.to_string().contains("small.exr"),
        "{e}"
    );
    let mut z = vec![1.0; 256];
    z[8 * 16 + 8] = f32::NAN;
    let nan = t.path().join("nan.exr");
    write_planes(&nan, 16, 16, &xyz, &[vec![0.0; 256], vec![0.0; 256], z]).unwrap();
    let e = svbrdf_inspector::eval::evaluate_normals(&cap_dir, &gt, &nan).unwrap_err();
    assert!(
        e.to_string().contains("nan.exr") && e.to_string().contains("col 8, row 8"),
        "{e}"
    );
    // A 16-bit PNG normal map ((n + 1) / 2) of the truth reads back within its
    // quantisation.
    let truth = ground_truth(&spec);
    let png_path = t.path().join("normals.png");
    let bytes: Vec<u8> = truth
        .normal
        .iter()
        .flat_map(|n| n.map(|c| (f32::midpoint(c, 1.0) * 65535.0).round() as u16))
        .flat_map(u16::to_be_bytes)
        .collect();
    let f = std::fs::File::create(&png_path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), 16, 16);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Sixteen);
    enc.write_header()
        .unwrap()
        .write_image_data(&bytes)
        .unwrap();
    let r = svbrdf_inspector::eval::evaluate_normals(&cap_dir, &gt, &png_path).unwrap();
    assert!(r.errors.all.mean_deg.unwrap() < 0.01, "{r:?}");
}

/// Mean |measured - re-rendered| over every valid RGB observation of the mask
/// (the measurement model of a directional capture: `pi f (n . l)`).
fn capture_mad(cap: &DirectionalCapture, maps: &svbrdf_inspector::model::SvbrdfMaps) -> f64 {
    use svbrdf_inspector::io::observations::is_valid;
    use svbrdf_inspector::model::Vec3;
    let (mut sum, mut n) = (0.0f64, 0u64);
    for row in 0..cap.height {
        for col in 0..cap.width {
            let i = row * cap.width + col;
            if !cap.mask[i] || !maps.is_valid(i) {
                continue;
            }
            let (brdf, frame) = (maps.ward(i), maps.frame(i));
            for (k, &l) in cap.light_dirs.iter().enumerate() {
                let f = brdf.eval(frame.to_local(l), frame.to_local(Vec3::Z));
                let cos = frame.n.dot(l).max(0.0);
                for (c, fc) in f.iter().enumerate() {
                    let m = cap.rgb.get(3 * k + c, col, row);
                    if is_valid(m) {
                        let pred = std::f32::consts::PI * fc * cos;
                        sum += f64::from((pred - m.to_f32()).abs());
                        n += 1;
                    }
                }
            }
        }
    }
    sum / n.max(1) as f64
}

/// The L2 oracle: a brute-force multi-start least-squares fit of the Ward
/// model (16 coarse starts, 200 iterations, no robust loss) at the same pixels.
fn l2_oracle() -> ReferenceSettings {
    ReferenceSettings {
        starts: 16,
        max_iterations: 200,
        robust_scale: 1e6,
        adaptive_scale: false,
        tolerance: 1e-7,
        ..ReferenceSettings::default()
    }
}

#[test]
fn on_materials_that_are_not_ward_the_fit_explains_its_inputs_as_well_as_l2() {
    use svbrdf_inspector::sim::capture::CaptureShape;
    use svbrdf_inspector::sim::truth::TruthBrdf;
    let t = TempDir::new("mismatch");
    // (name, truth, shape, exposure, bounce, misregistration px): the threads
    // cast shadows; an exposure of 2 clips every highlight; the bounce is one
    // bounce of light between the threads; misregistered images are shifted by
    // up to 0.5 px against the mask and the truth.
    let cases = [
        ("ward sphere", "ward", CaptureShape::Sphere, 0.5, false, 0.0),
        ("ggx sphere", "ggx", CaptureShape::Sphere, 0.5, false, 0.0),
        (
            "ggx-aniso sphere",
            "ggx-aniso",
            CaptureShape::Sphere,
            0.5,
            false,
            0.0,
        ),
        (
            "sheen sphere",
            "sheen",
            CaptureShape::Sphere,
            0.5,
            false,
            0.0,
        ),
        (
            "sheen sphere, clipped",
            "sheen",
            CaptureShape::Sphere,
            2.0,
            false,
            0.0,
        ),
        (
            "ggx sphere, misregistered",
            "ggx",
            CaptureShape::Sphere,
            0.5,
            false,
            0.5,
        ),
        (
            "ggx threads, shadows",
            "ggx",
            CaptureShape::Ridges,
            0.5,
            false,
            0.0,
        ),
        (
            "sheen threads, shadows",
            "sheen",
            CaptureShape::Ridges,
            0.5,
            false,
            0.0,
        ),
        (
            "ward threads, bounce",
            "ward",
            CaptureShape::Ridges,
            0.5,
            true,
            0.0,
        ),
        (
            "sheen threads, bounce",
            "sheen",
            CaptureShape::Ridges,
            0.5,
            true,
            0.0,
        ),
    ];
    println!(
        "{:<24} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10}",
        "capture", "MAD fit", "MAD L2", "ratio", "normal fit", "normal L2", "a_d MAE"
    );
    for (k, (name, brdf, shape, exposure, bounce, misregistration_px)) in
        cases.into_iter().enumerate()
    {
        let dir = t.path().join(format!("c{k}"));
        std::fs::create_dir_all(&dir).unwrap();
        let spec = CaptureSpec {
            shape,
            size: 20,
            exposure,
            brdf: TruthBrdf::named(brdf).unwrap(),
            interreflection: bounce,
            misregistration_px,
            ..CaptureSpec::default()
        };
        write_capture(&dir, &spec).unwrap();
        let cap = DirectionalCapture::read(&dir, &mut |_| true).unwrap();
        let src = DirectionalSource::new(&cap);
        let fit = |s: &ReferenceSettings| fit_source(&src, None, s, &|_| true, &|_| {}).unwrap().0;
        let ours = fit(&ReferenceSettings::default());
        let oracle = fit(&l2_oracle());
        let (b, o) = (capture_mad(&cap, &ours), capture_mad(&cap, &oracle));
        let truth = ground_truth(&spec);
        let ne = |m: &svbrdf_inspector::model::SvbrdfMaps| {
            normal_errors(&truth.normal, &m.normal, &cap.mask, m.validity.as_deref())
                .all
                .mean_deg
                .unwrap()
        };
        let (mut ad, mut n) = (0.0f64, 0);
        for (i, &m) in cap.mask.iter().enumerate() {
            if m && ours.is_valid(i) {
                for c in 0..3 {
                    ad += f64::from((ours.diffuse[i][c] - truth.diffuse[i][c]).abs());
                    n += 1;
                }
            }
        }
        println!(
            "{name:<24} {b:>9.5} {o:>9.5} {:>9.3} {:>10.2} {:>10.2} {:>10.4}",
            b / o,
            ne(&ours),
            ne(&oracle),
            ad / f64::from(n.max(1))
        );
        // Goals: where nothing is an outlier, the measurements explained as well
        // as by the L2 optimum of the same model; where cast shadows are (which
        // L2 bends the fit to explain, lowering its residuals there), a truer
        // fit than L2's.
        if bounce {
            // Modelled by neither fit (20 px: 8.0 and 5.6 degrees against L2's
            // 10.5 and 10.7): still truer than L2.
            assert!(
                ne(&ours) < ne(&oracle),
                "{name}: normal {} vs L2's {}",
                ne(&ours),
                ne(&oracle)
            );
        } else if shape == CaptureShape::Ridges || misregistration_px > 0.0 {
            // Misregistration mixes the background into the rim's pixels: an
            // outlier like a shadow.
            assert!(
                ne(&ours) < 0.75 * ne(&oracle),
                "{name}: normal {} vs L2's {}",
                ne(&ours),
                ne(&oracle)
            );
        } else {
            assert!(b <= 1.02 * o, "{name}: MAD {b} vs the L2 oracle's {o}");
        }
    }
}

#[test]
fn the_learned_fit_of_a_sphere_reaches_the_rim() {
    use svbrdf_inspector::learned::tokens::TokenSource;
    use svbrdf_inspector::learned::{LearnedModel, Variant, fit_learned};
    let t = TempDir::new("sphere-learned");
    let spec = CaptureSpec {
        size: 40,
        ..CaptureSpec::default()
    };
    write_capture(t.path(), &spec).unwrap();
    let cap = DirectionalCapture::read(t.path(), &mut |_| true).unwrap();
    let model = LearnedModel::shipped(Variant::Patch).unwrap();
    let (maps, stats) =
        fit_learned(&TokenSource::directional(&cap), &model, &mut |_, _| true).unwrap();
    let e = normal_errors(
        &ground_truth(&spec).normal,
        &maps.normal,
        &cap.mask,
        maps.validity.as_deref(),
    );
    println!("learned fit of the sphere: {e:?}; {stats:?}");
    // The network alone misses steep normals (26-34 degrees at zenith 60-85);
    // the refinement starts from the shadow-robust Lambertian normal where it
    // explains the pixel better (before: 24 and 33 degrees in these bands).
    for k in 0..3 {
        assert!(band(&e, k) < 1.0, "band {k}: {e:?}");
    }
    assert!(band(&e, 3) < 3.0, "rim: {e:?}");
}

#[test]
fn scanner_sets_whose_truth_is_not_ward_keep_their_normals() {
    use svbrdf_inspector::fit::observations::ScannerSource;
    use svbrdf_inspector::io::normal_map::read_normal_map;
    use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
    use svbrdf_inspector::sim::scanner::{ScanSettings, ScanTruth};
    use svbrdf_inspector::sim::{SetSpec, simulate_set};
    let t = TempDir::new("scanner-truths");
    for (name, settings) in [
        (
            "ggx, clipped at 0.8",
            ScanSettings {
                truth: ScanTruth::Ggx,
                saturation: Some(0.8),
                lls: false,
                ..ScanSettings::default()
            },
        ),
        (
            "sheen, LEDs 3 mm off, 5 % drift",
            ScanSettings {
                truth: ScanTruth::Sheen,
                led_error_mm: 3.0,
                drift: 0.05,
                lls: false,
                ..ScanSettings::default()
            },
        ),
    ] {
        let dir = t.path().join(name.split(',').next().unwrap());
        let spec = SetSpec {
            materials: 1,
            size: 16,
            seed: 4,
            settings: settings.clone(),
            ..SetSpec::default()
        };
        let d = simulate_set(&dir, &spec, &mut |_, _, _| true).unwrap()[0].clone();
        assert!(
            !d.join("fits/ground-truth").exists(),
            "no Ward truth to write"
        );
        let m = Material::load(&d, LoadOptions::default(), &mut |_| true).unwrap();
        if settings.saturation.is_some() {
            let clipped = (0..m.pan.images())
                .flat_map(|k| (0..16).map(move |c| (k, c)))
                .filter(|&(k, c)| m.pan.get(k, c, 8).to_f32() == -1.0)
                .count();
            assert!(clipped > 0, "{name}: nothing clipped");
        }
        let (fit, _) = fit_source(
            &ScannerSource::new(&m),
            None,
            &ReferenceSettings::default(),
            &|_| true,
            &|_| {},
        )
        .unwrap();
        let mask = vec![true; 256];
        let truth = read_normal_map(&d.join("truth/normal.exr"), 16, 16, &mask).unwrap();
        let e = normal_errors(&truth.normals, &fit.normal, &mask, fit.validity.as_deref());
        println!("scanner, {name}: normal error {:?} deg", e.all.mean_deg);
        assert!(e.all.mean_deg.unwrap() < 1.0, "{name}: {e:?}");
    }
}

#[test]
fn threads_that_shadow_each_other_keep_their_normals() {
    use svbrdf_inspector::sim::capture::CaptureShape;
    let t = TempDir::new("ridges");
    for (name, brdf) in [("ward", "ward"), ("ggx", "ggx")] {
        let spec = CaptureSpec {
            shape: CaptureShape::Ridges,
            size: 48,
            brdf: svbrdf_inspector::sim::truth::TruthBrdf::named(brdf).unwrap(),
            ..CaptureSpec::default()
        };
        let (e, _, _) = fit_sphere(&t.path().join(name), &spec);
        println!("threads with cast shadows, {name}: {e:?}");
        // Before the Lambertian start dropped cast shadows: 36 degrees at 60-75.
        for k in 0..3 {
            assert!(band(&e, k) < 1.0, "{name}, band {k}: {e:?}");
        }
    }
}

#[test]
fn inter_reflection_between_threads_is_measured_and_bounded() {
    use svbrdf_inspector::sim::capture::CaptureShape;
    let t = TempDir::new("ridges-bounce");
    let spec = CaptureSpec {
        shape: CaptureShape::Ridges,
        size: 48,
        interreflection: true,
        ..CaptureSpec::default()
    };
    let (e, _, _) = fit_sphere(t.path(), &spec);
    println!("threads with one bounce between them, ward: {e:?}");
    // The ridges' tops see no other thread and keep their normals. The fit does
    // not model the bounce, which biases the flanks (64 px, closing note: 7.0
    // degrees at 30-60 and 31 at 60-75, against 0.06 and 0.2 without it); the
    // bounds fail CI if that gets worse.
    assert!(band(&e, 0) < 1.0, "tops: {e:?}");
    assert!(band(&e, 1) < 12.0, "flanks: {e:?}");
    assert!(e.all.mean_deg.unwrap() < 12.0, "{e:?}");
}

#[test]
fn steep_scanner_geometry_keeps_its_normals_to_the_rim() {
    use svbrdf_inspector::fit::observations::ScannerSource;
    use svbrdf_inspector::io::maps_folder::read_fit;
    use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
    use svbrdf_inspector::sim::scanner::ScanSettings;
    use svbrdf_inspector::sim::steep::Geometry;
    use svbrdf_inspector::sim::{SetSpec, simulate_set};
    let t = TempDir::new("steep-scanner");
    // The ridges need 64 px for pixel centres on their flanks beyond 75 degrees.
    for (geometry, n) in [(Geometry::Ridges, 64), (Geometry::Dome, 32)] {
        let spec = SetSpec {
            materials: 1,
            size: n,
            seed: 9,
            settings: ScanSettings {
                lls: false,
                ..ScanSettings::default()
            },
            geometry,
        };
        let dir = t.path().join(format!("{geometry:?}"));
        let d = simulate_set(&dir, &spec, &mut |_, _, _| true).unwrap()[0].clone();
        let (truth, _) = read_fit(&d.join("fits/ground-truth")).unwrap();
        let m = Material::load(&d, LoadOptions::default(), &mut |_| true).unwrap();
        let (fit, _) = fit_source(
            &ScannerSource::new(&m),
            None,
            &ReferenceSettings::default(),
            &|_| true,
            &|_| {},
        )
        .unwrap();
        let mask = vec![true; n * n];
        let e = normal_errors(&truth.normal, &fit.normal, &mask, fit.validity.as_deref());
        println!("scanner, {geometry:?}, Ward truth: {e:?}");
        assert!(e.bands[3].pixels > 0, "{geometry:?}: nothing steep: {e:?}");
        // 64 px (closing note): at most 0.09 degrees in any band.
        for k in 0..4 {
            assert!(band(&e, k) < 1.0, "{geometry:?}, band {k}: {e:?}");
        }
    }
}
