//! The perceptual errors against independent references: CIEDE2000 against
//! Sharma, Wu and Dalal's published test pairs ("The CIEDE2000 color-difference
//! formula: implementation notes, supplementary test data, and mathematical
//! observations", Color Res. Appl. 30(1), 2005, Table 1), and FLIP against
//! NVIDIA's own Python package (`flip-evaluator` on PyPI) on image pairs.

use svbrdf_inspector::metrics::perceptual::{
    FLIP_PIXELS_PER_DEGREE, ImagePair, delta_e2000, displayed_pair, flip_map, mean_finite,
};

/// Table 1: L*a*b* of sample 1 and sample 2, and their Delta E 2000, all 34.
const SHARMA_2005: [([f64; 3], [f64; 3], f64); 34] = [
    (
        [50.0000, 2.6772, -79.7751],
        [50.0000, 0.0000, -82.7485],
        2.0425,
    ),
    (
        [50.0000, 3.1571, -77.2803],
        [50.0000, 0.0000, -82.7485],
        2.8615,
    ),
    (
        [50.0000, 2.8361, -74.0200],
        [50.0000, 0.0000, -82.7485],
        3.4412,
    ),
    (
        [50.0000, -1.3802, -84.2814],
        [50.0000, 0.0000, -82.7485],
        1.0000,
    ),
    (
        [50.0000, -1.1848, -84.8006],
        [50.0000, 0.0000, -82.7485],
        1.0000,
    ),
    (
        [50.0000, -0.9009, -85.5211],
        [50.0000, 0.0000, -82.7485],
        1.0000,
    ),
    (
        [50.0000, 0.0000, 0.0000],
        [50.0000, -1.0000, 2.0000],
        2.3669,
    ),
    (
        [50.0000, -1.0000, 2.0000],
        [50.0000, 0.0000, 0.0000],
        2.3669,
    ),
    (
        [50.0000, 2.4900, -0.0010],
        [50.0000, -2.4900, 0.0009],
        7.1792,
    ),
    (
        [50.0000, 2.4900, -0.0010],
        [50.0000, -2.4900, 0.0010],
        7.1792,
    ),
    (
        [50.0000, 2.4900, -0.0010],
        [50.0000, -2.4900, 0.0011],
        7.2195,
    ),
    (
        [50.0000, 2.4900, -0.0010],
        [50.0000, -2.4900, 0.0012],
        7.2195,
    ),
    (
        [50.0000, -0.0010, 2.4900],
        [50.0000, 0.0009, -2.4900],
        4.8045,
    ),
    (
        [50.0000, -0.0010, 2.4900],
        [50.0000, 0.0010, -2.4900],
        4.8045,
    ),
    (
        [50.0000, -0.0010, 2.4900],
        [50.0000, 0.0011, -2.4900],
        4.7461,
    ),
    (
        [50.0000, 2.5000, 0.0000],
        [50.0000, 0.0000, -2.5000],
        4.3065,
    ),
    (
        [50.0000, 2.5000, 0.0000],
        [73.0000, 25.0000, -18.0000],
        27.1492,
    ),
    (
        [50.0000, 2.5000, 0.0000],
        [61.0000, -5.0000, 29.0000],
        22.8977,
    ),
    (
        [50.0000, 2.5000, 0.0000],
        [56.0000, -27.0000, -3.0000],
        31.9030,
    ),
    (
        [50.0000, 2.5000, 0.0000],
        [58.0000, 24.0000, 15.0000],
        19.4535,
    ),
    ([50.0000, 2.5000, 0.0000], [50.0000, 3.1736, 0.5854], 1.0000),
    ([50.0000, 2.5000, 0.0000], [50.0000, 3.2972, 0.0000], 1.0000),
    ([50.0000, 2.5000, 0.0000], [50.0000, 1.8634, 0.5757], 1.0000),
    ([50.0000, 2.5000, 0.0000], [50.0000, 3.2592, 0.3350], 1.0000),
    (
        [60.2574, -34.0099, 36.2677],
        [60.4626, -34.1751, 39.4387],
        1.2644,
    ),
    (
        [63.0109, -31.0961, -5.8663],
        [62.8187, -29.7946, -4.0864],
        1.2630,
    ),
    (
        [61.2901, 3.7196, -5.3901],
        [61.4292, 2.2480, -4.9620],
        1.8731,
    ),
    (
        [35.0831, -44.1164, 3.7933],
        [35.0232, -40.0716, 1.5901],
        1.8645,
    ),
    (
        [22.7233, 20.0904, -46.6940],
        [23.0331, 14.9730, -42.5619],
        2.0373,
    ),
    (
        [36.4612, 47.8580, 18.3852],
        [36.2715, 50.5065, 21.2231],
        1.4146,
    ),
    (
        [90.8027, -2.0831, 1.4410],
        [91.1528, -1.6435, 0.0447],
        1.4441,
    ),
    (
        [90.9257, -0.5406, -0.9208],
        [88.6381, -0.8985, -0.7239],
        1.5381,
    ),
    (
        [6.7747, -0.2908, -2.4247],
        [5.8714, -0.0985, -2.2286],
        0.6377,
    ),
    (
        [2.0776, 0.0795, -1.1350],
        [0.9033, -0.0636, -0.5514],
        0.9082,
    ),
];

#[test]
fn delta_e_2000_reproduces_sharma_wu_dalal_table_1_to_4_decimals() {
    println!("pair | L1 a1 b1 | L2 a2 b2 | published | ours");
    let mut worst = 0.0f64;
    for (k, (a, b, want)) in SHARMA_2005.iter().enumerate() {
        let got = delta_e2000(*a, *b);
        // Symmetric, as the formula is.
        let back = delta_e2000(*b, *a);
        println!("{:2} | {a:?} | {b:?} | {want:.4} | {got:.4}", k + 1);
        assert!(
            (got - want).abs() < 0.5e-4,
            "pair {}: {got:.6} vs published {want:.4}",
            k + 1
        );
        assert!((got - back).abs() < 1e-9, "pair {} not symmetric", k + 1);
        worst = worst.max((got - want).abs());
    }
    println!("largest difference from the published values: {worst:.2e}");
}

/// Whether python3 with NVIDIA's `flip_evaluator` is here. Where
/// `SVBRDF_FLIP_REQUIRED` is set (CI installs it), its absence fails the test.
fn have_flip_evaluator() -> bool {
    let have = std::process::Command::new("python3")
        .args(["-c", "import flip_evaluator"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        assert!(
            std::env::var_os("SVBRDF_FLIP_REQUIRED").is_none(),
            "SVBRDF_FLIP_REQUIRED is set but python3 cannot import flip_evaluator (pip install flip-evaluator)"
        );
        println!(
            "note: python3 with flip_evaluator (pip install flip-evaluator) is not here; skipping the FLIP comparison"
        );
    }
    have
}

/// A deterministic pseudo-random value in [0, 1).
fn hash01(i: u32) -> f32 {
    let mut x = i.wrapping_mul(0x9E37_79B9) ^ 0x85EB_CA6B;
    x ^= x >> 15;
    x = x.wrapping_mul(0x2C1B_3C6D);
    x ^= x >> 12;
    (x >> 8) as f32 / (1u32 << 24) as f32
}

/// A linear RGB image.
type Rgb = Vec<[f32; 3]>;

/// The test's image pairs (linear RGB, 64 x 48): what each stands for.
fn pairs(w: usize, h: usize) -> Vec<(&'static str, Rgb, Rgb)> {
    let n = w * h;
    let xy = |i: usize| ((i % w) as f32 / w as f32, (i / w) as f32 / h as f32);
    // A weave-like texture with a highlight.
    let texture: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let (x, y) = xy(i);
            let weave = 0.5 + 0.5 * ((x * 40.0).sin() * (y * 40.0).cos());
            let spot = (-((x - 0.6).powi(2) + (y - 0.4).powi(2)) * 30.0).exp();
            [
                0.3 * weave + spot,
                0.2 * weave + 0.8 * spot,
                0.1 + 0.6 * spot,
            ]
        })
        .collect();
    // The same, its highlight predicted dark (the clipped-highlight failure).
    let dark_highlight: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let (x, y) = xy(i);
            let spot = (-((x - 0.6).powi(2) + (y - 0.4).powi(2)) * 30.0).exp();
            texture[i].map(|c| c - 0.7 * spot * c)
        })
        .collect();
    // Noise added, and a box-blurred copy (texture lost).
    let noisy: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let e = 0.08 * (hash01(i as u32) - 0.5);
            texture[i].map(|c| c + e)
        })
        .collect();
    let blurred: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let (c, r) = ((i % w) as isize, (i / w) as isize);
            let mut s = [0.0f32; 3];
            let mut k = 0.0;
            for dr in -2..=2 {
                for dc in -2..=2 {
                    let (cc, rr) = (c + dc, r + dr);
                    if (0..w as isize).contains(&cc) && (0..h as isize).contains(&rr) {
                        let p = texture[rr as usize * w + cc as usize];
                        for ch in 0..3 {
                            s[ch] += p[ch];
                        }
                        k += 1.0;
                    }
                }
            }
            s.map(|v| v / k)
        })
        .collect();
    vec![
        ("highlight predicted dark", texture.clone(), dark_highlight),
        ("noise +-0.04", texture.clone(), noisy),
        ("5 x 5 box blur", texture, blurred),
    ]
}

#[test]
fn flip_matches_nvidias_python_package_on_image_pairs() {
    if !have_flip_evaluator() {
        return;
    }
    let (w, h) = (64usize, 48usize);
    let tmp = crate::common::TempDir::new("flip");
    let dir = tmp.path();
    println!(
        "pair | mean FLIP (ours, nv-flip) | mean FLIP (flip-evaluator) | largest per-pixel difference"
    );
    let mut all = pairs(w, h);
    // The highlight pair again with a masked 6 x 6 block (no measurement):
    // filled alike in both images, left out of our mean and our map.
    let masked = all[0].clone();
    all.push(("highlight, 6 x 6 masked", masked.1, masked.2));
    for (k, (what, reference, test)) in all.into_iter().enumerate() {
        let valid: Vec<bool> = (0..w * h)
            .map(|i| !(k == 3 && (20..26).contains(&(i % w)) && (10..16).contains(&(i / w))))
            .collect();
        let images = ImagePair {
            width: w,
            height: h,
            reference: &reference,
            test: &test,
            valid: &valid,
        };
        let ours = flip_map(&images, 0.0).unwrap();
        // What FLIP saw, as PNG files for NVIDIA's package to read.
        let (shown_ref, shown_test) = displayed_pair(&images, 0.0);
        let paths: Vec<std::path::PathBuf> = [("ref", &shown_ref), ("test", &shown_test)]
            .iter()
            .map(|(n, img)| {
                let p = dir.join(format!("{k}-{n}.png"));
                std::fs::write(&p, svbrdf_inspector::io::output::png_bytes(w, h, img)).unwrap();
                p
            })
            .collect();
        let map_path = dir.join(format!("{k}-map.f32"));
        let script = format!(
            "import flip_evaluator as f\n\
             m, mean, _ = f.evaluate({:?}, {:?}, 'LDR', inputsRGB=True, applyMagma=False, parameters={{'ppd': {}}})\n\
             m.astype('<f4').tofile({:?})\n\
             print(repr(float(mean)))\n",
            paths[0].to_str().unwrap(),
            paths[1].to_str().unwrap(),
            FLIP_PIXELS_PER_DEGREE,
            map_path.to_str().unwrap()
        );
        let o = std::process::Command::new("python3")
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "flip_evaluator failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let theirs_mean: f64 = String::from_utf8_lossy(&o.stdout).trim().parse().unwrap();
        let theirs: Vec<f32> = std::fs::read(&map_path)
            .unwrap()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(theirs.len(), w * h, "{what}: map size");
        let ours_mean = mean_finite(&ours).unwrap();
        let worst = ours
            .iter()
            .zip(&theirs)
            .filter(|(a, _)| a.is_finite())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        // Their mean counts the filled pixels too; ours leaves them out.
        let theirs_mean = if valid.iter().all(|&v| v) {
            theirs_mean
        } else {
            let kept: Vec<f32> = theirs
                .iter()
                .zip(&valid)
                .filter(|(_, v)| **v)
                .map(|(e, _)| *e)
                .collect();
            mean_finite(&kept).unwrap()
        };
        println!("{what} | {ours_mean:.5} | {theirs_mean:.5} | {worst:.2e}");
        assert!(ours_mean > 0.005, "{what}: a visible difference must show");
        assert!(
            (ours_mean - theirs_mean).abs() < 1e-3 * theirs_mean.max(0.01),
            "{what}: mean FLIP {ours_mean} vs flip-evaluator {theirs_mean}"
        );
        assert!(worst < 1e-3, "{what}: a pixel differs by {worst}");
    }
}

#[test]
fn render_error_writes_the_map_the_library_computes_and_says_its_mean() {
    use svbrdf_inspector::io::fits::read_any_fit;
    use svbrdf_inspector::io::images::observations;
    use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
    use svbrdf_inspector::metrics::perceptual::delta_e2000_map;
    let tmp = crate::common::TempDir::new("render-error");
    let dirs = crate::common::simulate(tmp.path(), 1, 24, 5, 0.03, false);
    let m = &dirs[0];
    let gt = m.join("fits/ground-truth");
    let mat = Material::load(m, LoadOptions::default(), &mut |_| true).unwrap();
    let maps = read_any_fit(&gt).unwrap();
    // A poly image (three channels) named without its colour.
    let obs = observations(&mat);
    let red = obs.iter().find(|o| o.name.colour.is_some()).unwrap();
    let name = red.name.without_colour().to_string();
    let channels: Vec<_> = obs
        .iter()
        .filter(|o| o.name.without_colour() == red.name.without_colour() && o.name.colour.is_some())
        .collect();
    let n = mat.width * mat.height;
    let mut meas = vec![[0.0f32; 3]; n];
    let mut fit = vec![[0.0f32; 3]; n];
    let mut plane = vec![0.0; n];
    for (c, im) in channels.iter().enumerate() {
        im.values_into(&mat, &mut plane);
        for i in 0..n {
            meas[i][c] = plane[i];
        }
        svbrdf_inspector::rerender::render_observation(
            &maps,
            &mat.xyz_mm,
            &im.geometry,
            &mut plane,
        );
        for i in 0..n {
            fit[i][c] = plane[i];
        }
    }
    let valid: Vec<bool> = (0..n)
        .map(|i| meas[i].iter().chain(&fit[i]).all(|v| *v >= 0.0))
        .collect();
    let want = delta_e2000_map(
        &ImagePair {
            width: mat.width,
            height: mat.height,
            reference: &meas,
            test: &fit,
            valid: &valid,
        },
        1.0,
    )
    .unwrap();

    let out = tmp.path().join("de.exr");
    let (code, text) = crate::common::run(&[
        "render",
        "--material",
        m.to_str().unwrap(),
        "--fit",
        gt.to_str().unwrap(),
        "--image",
        &name,
        "--error",
        "deltae2000",
        "--exposure",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    let (w, h, planes) = svbrdf_inspector::io::exr_io::read_channels_f32(&out, &["Y"]).unwrap();
    assert_eq!((w, h), (mat.width, mat.height));
    for (k, (got, want)) in planes[0].iter().zip(&want).enumerate() {
        assert!(
            (got.is_nan() && want.is_nan()) || (got - want).abs() < 1e-5,
            "pixel {k}: {got} vs {want}"
        );
    }
    let mean = mean_finite(&want).unwrap();
    // 3 % noise on a ground-truth rendering: visible but small.
    assert!(mean > 0.05 && mean < 5.0, "mean Delta E {mean}");
    assert!(
        text.contains(&format!("deltae2000: mean {mean:.4}")),
        "{text}"
    );

    // FLIP as PNG; a fit against itself has no error.
    let png = tmp.path().join("flip.png");
    let (code, text) = crate::common::run(&[
        "render",
        "--material",
        m.to_str().unwrap(),
        "--fit",
        gt.to_str().unwrap(),
        "--image",
        &name,
        "--error",
        "flip",
        "--against",
        gt.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("flip: mean 0.0000"), "{text}");
    assert!(png.is_file());

    // Asked wrongly: a clear message, nothing written.
    let bad = tmp.path().join("bad.exr");
    let (code, text) = crate::common::run(&[
        "render",
        "--material",
        m.to_str().unwrap(),
        "--fit",
        gt.to_str().unwrap(),
        "--light",
        "0,0,500",
        "--error",
        "flip",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(text.contains("--image"), "{text}");
    let (code, text) = crate::common::run(&[
        "render",
        "--material",
        m.to_str().unwrap(),
        "--fit",
        gt.to_str().unwrap(),
        "--image",
        &name,
        "--error",
        "ssim",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(text.contains("flip and deltae2000"), "{text}");
    assert!(!bad.exists());
}

#[test]
fn eval_reports_a_mean_flip_per_pair_that_sees_a_spoilt_fit() {
    use svbrdf_inspector::eval::{FitRoles, evaluate_material, to_csv};
    use svbrdf_inspector::io::maps_folder::{Producer, read_fit, write_fit};
    let t = crate::common::TempDir::new("eval-flip");
    let dirs = crate::common::simulate(t.path(), 1, 24, 7, 0.02, false);
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let p = Producer {
        method: "test".into(),
        settings: serde_json::Value::Null,
        seconds: 0.0,
    };
    // REF is the truth itself; OURS the truth with its diffuse albedo 30 % darker.
    write_fit(&dirs[0].join("fits/reference"), &gt, &p).unwrap();
    let mut dark = gt.clone();
    for d in &mut dark.diffuse {
        *d = d.map(|c| 0.7 * c);
    }
    write_fit(&dirs[0].join("fits/learned"), &dark, &p).unwrap();
    let r = evaluate_material(&dirs[0], &FitRoles::default(), &|_| true).unwrap();
    println!("mean FLIP: {:?}", r.flip);
    let f = |k: &str| r.flip[k];
    // The same fit: the same FLIP against the measurement, to the last bit.
    assert_eq!(f("measured_reference"), f("measured_ground_truth"));
    // Noise alone is a small FLIP; a 30 % darker albedo a large one, against
    // the measurement and against REF alike.
    assert!(f("measured_reference") < 0.1, "{:?}", r.flip);
    assert!(
        f("learned_reference") > 2.0 * f("measured_reference"),
        "{:?}",
        r.flip
    );
    assert!(
        f("measured_learned") > f("measured_reference"),
        "{:?}",
        r.flip
    );
    let report = svbrdf_inspector::eval::Report {
        format: svbrdf_inspector::eval::REPORT_FORMAT.into(),
        version: svbrdf_inspector::eval::REPORT_VERSION,
        set: String::new(),
        fits: FitRoles::default(),
        materials: vec![r.clone()],
    };
    let csv = to_csv(&report);
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = head
        .iter()
        .position(|h| *h == "flip_learned_reference")
        .unwrap();
    let v: f64 = row[col].parse().unwrap();
    assert!((v - f("learned_reference")).abs() < 1e-6 * v, "{v}");
}

#[test]
fn eval_region_restricts_every_pair_to_its_pixels_by_numbers_or_by_name() {
    use svbrdf_inspector::eval::{FitRoles, evaluate_material, evaluate_material_in};
    use svbrdf_inspector::io::maps_folder::{Producer, read_fit, write_fit};
    use svbrdf_inspector::metrics::region::Rect;
    use svbrdf_inspector::metrics::regions_file::{Regions, SavedRegion};
    let t = crate::common::TempDir::new("eval-region");
    let dirs = crate::common::simulate(t.path(), 1, 24, 9, 0.01, false);
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let p = Producer {
        method: "test".into(),
        settings: serde_json::Value::Null,
        seconds: 0.0,
    };
    write_fit(&dirs[0].join("fits/reference"), &gt, &p).unwrap();
    // OURS is the truth but for its top-left 12 x 12 quadrant, 40 % darker.
    let mut spoilt = gt.clone();
    for i in 0..24 * 24 {
        if i % 24 < 12 && i / 24 < 12 {
            spoilt.diffuse[i] = spoilt.diffuse[i].map(|c| 0.6 * c);
        }
    }
    write_fit(&dirs[0].join("fits/learned"), &spoilt, &p).unwrap();
    let roles = FitRoles::default();
    let whole = evaluate_material(&dirs[0], &roles, &|_| true).unwrap();
    let bad = evaluate_material_in(&dirs[0], &roles, Some("0,0,12,12"), &|_| true).unwrap();
    let good = evaluate_material_in(&dirs[0], &roles, Some("12,12,12,12"), &|_| true).unwrap();
    let lr = |r: &svbrdf_inspector::eval::MaterialReport| r.mad["learned_reference"];
    println!(
        "MAD OURS vs REF: whole {:.5}, spoilt quadrant {:.5}, clean quadrant {:.5}; FLIP {:.4} / {:.4}",
        lr(&whole),
        lr(&bad),
        lr(&good),
        bad.flip["learned_reference"],
        good.flip["learned_reference"]
    );
    assert_eq!(lr(&good), 0.0, "the same maps there");
    assert!(
        lr(&bad) > 3.0 * lr(&whole),
        "a quarter of the pixels carry it all"
    );
    assert_eq!(good.flip["learned_reference"], 0.0);
    assert!(bad.flip["learned_reference"] > 0.05);
    // Same normaliser as the whole material; fewer observations.
    assert_eq!(bad.normaliser, whole.normaliser);
    assert!(bad.observations < whole.observations / 3);
    assert_eq!(
        bad.region,
        Some(Rect {
            x: 0,
            y: 0,
            w: 12,
            h: 12
        })
    );
    assert!(bad.params["learned_vs_reference"].diffuse_mae > 0.0);
    assert_eq!(good.params["learned_vs_reference"].diffuse_mae, 0.0);

    // By name, saved with the set: the same numbers.
    let mut regions = Regions::default();
    regions.put(
        "mat0001",
        &SavedRegion {
            name: "dark corner".into(),
            rect: Rect {
                x: 0,
                y: 0,
                w: 12,
                h: 12,
            },
            material_size: [24, 24],
        },
    );
    regions.save(t.path()).unwrap();
    let named = evaluate_material_in(&dirs[0], &roles, Some("dark corner"), &|_| true).unwrap();
    assert_eq!(named.mad, bad.mad);

    // Cut to the image (noted), outside (a problem, no numbers), and the CLI.
    let cut = evaluate_material_in(&dirs[0], &roles, Some("20,20,10,10"), &|_| true).unwrap();
    assert_eq!(
        cut.region,
        Some(Rect {
            x: 20,
            y: 20,
            w: 4,
            h: 4
        })
    );
    assert!(
        cut.problems.iter().any(|p| p.contains("cut")),
        "{:?}",
        cut.problems
    );
    let out = evaluate_material_in(&dirs[0], &roles, Some("30,0,4,4"), &|_| true).unwrap();
    assert!(out.mad.is_empty());
    assert!(
        out.problems[0].contains("outside the 24 x 24"),
        "{:?}",
        out.problems
    );
    let report = t.path().join("r.json");
    let (code, text) = crate::common::run(&[
        "eval",
        "--set",
        t.path().to_str().unwrap(),
        "--region",
        "dark corner",
        "--out",
        report.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    assert!(
        text.contains("mat0001: every number over region x 0 y 0, 12 x 12 px"),
        "{text}"
    );
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(json["materials"][0]["region"]["w"], 12);
}

#[test]
fn a_poly_channel_is_judged_with_its_image_s_other_two_channels() {
    use svbrdf_inspector::io::images::observations;
    use svbrdf_inspector::io::maps_folder::read_fit;
    use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
    use svbrdf_inspector::metrics::perceptual::{
        Perceptual, Source, displayed_images, observation_map,
    };
    let t = crate::common::TempDir::new("poly-group");
    let dirs = crate::common::simulate(t.path(), 1, 16, 3, 0.02, false);
    let m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let obs = observations(&m);
    let groups = displayed_images(&m);
    // Every point-lit image once: pan images alone, poly images as three.
    assert_eq!(groups.iter().map(Vec::len).sum::<usize>(), obs.len());
    assert!(groups.iter().all(|g| g.len() == 1 || g.len() == 3));
    let red = obs.iter().position(|o| o.name.colour.is_some()).unwrap();
    let pair = (Source::Measured, Source::Fit(&gt));
    for kind in [Perceptual::Flip, Perceptual::DeltaE2000] {
        let r = observation_map(&m, red, pair, kind, 0.0).unwrap();
        let g = observation_map(&m, red + 1, pair, kind, 0.0).unwrap();
        let b = observation_map(&m, red + 2, pair, kind, 0.0).unwrap();
        assert!(
            r.iter().zip(&g).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{kind:?}"
        );
        assert!(
            r.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{kind:?}"
        );
        // A pan image is another map.
        let pan = observation_map(&m, 0, pair, kind, 0.0).unwrap();
        assert_ne!(pan, r, "{kind:?}");
    }
    // Past the point-lit images: none.
    assert!(observation_map(&m, obs.len(), pair, Perceptual::Flip, 0.0).is_none());
}
