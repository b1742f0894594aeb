//! The reference fit recovers the simulator's ground truth on a tiny set (looser
//! versions of the goals of docs/fitting.md#accuracy-goals, so that a regression fails CI), marks pixels
//! without observations invalid, and warm-starts from a fit.

use crate::common;

use common::{TempDir, simulate};
use svbrdf_inspector::fit::observations::ScannerSource;
use svbrdf_inspector::fit::reference::{ReferenceSettings, fit_source};
use svbrdf_inspector::io::maps_folder::read_fit;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::metrics::clean_accuracy;
use svbrdf_inspector::metrics::compare_stacks;
use svbrdf_inspector::model::Vec3;

#[test]
fn recovers_ground_truth_on_clean_pixels() {
    let t = TempDir::new("ref-fit");
    let dirs = simulate(t.path(), 2, 16, 31, 0.01, false);
    for dir in &dirs {
        let m = Material::load(dir, LoadOptions::default(), &mut |_| true).unwrap();
        let (gt, _) = read_fit(&dir.join("fits/ground-truth")).unwrap();
        let src = ScannerSource::new(&m);
        let (fit, stats) = fit_source(
            &src,
            None,
            &ReferenceSettings::default(),
            &|_| true,
            &|_| {},
        )
        .unwrap();
        let acc = clean_accuracy(&src, &fit, &gt);
        let (n, normal_deg, ad, ls) = (
            acc.clean_pixels,
            acc.normal_deg,
            acc.diffuse_mae,
            acc.log_sigma_mae,
        );
        let cmp_fit = compare_stacks(&m, Some(&fit), None, &|_| true).unwrap();
        let cmp_gt = compare_stacks(&m, Some(&gt), None, &|_| true).unwrap();
        let (mad_fit, mad_gt) = (
            cmp_fit.measured_reference.unwrap().mad(1.0),
            cmp_gt.measured_reference.unwrap().mad(1.0),
        );
        println!(
            "{}: {n} clean pixels, normal {normal_deg:.3} deg, a_d MAE {ad:.4}, log sigma MAE {ls:.4}, MAD fit/GT {:.3}, {} iterations",
            dir.display(),
            mad_fit / mad_gt,
            stats.iterations
        );
        assert!(n > 20, "too few clean pixels");
        assert!(normal_deg < 3.0, "normal error {normal_deg}");
        assert!(ad < 0.02, "a_d MAE {ad}");
        assert!(ls < 0.2, "log sigma MAE {ls}");
        assert!(
            mad_fit <= 1.3 * mad_gt,
            "MAD {mad_fit} vs ground truth {mad_gt}"
        );
        assert_eq!(fit.check(), Ok(()));
    }
}

#[test]
fn fully_masked_pixels_are_marked_invalid_not_nan() {
    use svbrdf_inspector::io::observations::INVALID;
    let t = TempDir::new("ref-masked");
    let dirs = simulate(t.path(), 1, 8, 5, 0.01, false);
    let mut m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    for (col, row) in [(2, 3), (7, 7)] {
        for k in 0..m.pan.images() {
            m.pan.set(k, col, row, INVALID);
        }
        for k in 0..m.poly.images() {
            m.poly.set(k, col, row, INVALID);
        }
    }
    let src = ScannerSource::new(&m);
    let (fit, stats) = fit_source(
        &src,
        None,
        &ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .unwrap();
    let v = fit.validity.as_ref().expect("a validity map");
    assert_eq!(stats.invalid, 2);
    assert_eq!(v[3 * 8 + 2], 0.0);
    assert_eq!(v[7 * 8 + 7], 0.0);
    assert_eq!(v.iter().filter(|&&x| x == 1.0).count(), 62);
    assert_eq!(fit.check(), Ok(()));
    // It round-trips through the maps folder with its validity map.
    let out = t.path().join("fit");
    svbrdf_inspector::io::maps_folder::write_fit(
        &out,
        &fit,
        &svbrdf_inspector::io::maps_folder::Producer {
            method: "reference".into(),
            settings: serde_json::Value::Null,
            seconds: 0.0,
        },
    )
    .unwrap();
    let (back, _) = read_fit(&out).unwrap();
    assert_eq!(back.validity, fit.validity);
}

#[test]
fn warm_start_from_the_truth_needs_fewer_iterations_and_lands_close() {
    let t = TempDir::new("ref-warm");
    let dirs = simulate(t.path(), 1, 12, 6, 0.01, false);
    let m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let src = ScannerSource::new(&m);
    let s = ReferenceSettings::default();
    let (cold, cold_stats) = fit_source(&src, None, &s, &|_| true, &|_| {}).unwrap();
    let (warm, warm_stats) = fit_source(&src, Some(&gt), &s, &|_| true, &|_| {}).unwrap();
    println!(
        "iterations: cold {}, warm {}",
        cold_stats.iterations, warm_stats.iterations
    );
    assert!(warm_stats.iterations < cold_stats.iterations);
    let moved = svbrdf_inspector::metrics::param_errors(&warm, &cold).unwrap();
    assert!(
        moved.normal_deg < 2.0 && moved.diffuse_mae < 0.02,
        "{moved:?}"
    );
    // A warm start of another size is a typed error naming the fit.
    let small = svbrdf_inspector::model::SvbrdfMaps::uniform(
        4,
        4,
        1.0,
        1.0,
        &svbrdf_inspector::model::WardParams {
            diffuse: [0.5; 3],
            specular: [1.0; 3],
            f0: 0.04,
            sigma_x: 0.2,
            sigma_y: 0.2,
        },
    );
    let e = svbrdf_inspector::fit::reference::check_init(
        std::path::Path::new("other/fit"),
        &small,
        &src,
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("other/fit") && e.to_string().contains("4 x 4"),
        "{e}"
    );
}

#[test]
fn fits_a_directional_light_capture() {
    use svbrdf_inspector::fit::observations::DirectionalSource;
    use svbrdf_inspector::io::directional::DirectionalCapture;
    let t = TempDir::new("ref-dir");
    let (w, h) = (6usize, 5usize);
    let truth = common::directional_truth;
    common::write_directional_capture(t.path(), w, h, &truth);
    let cap = DirectionalCapture::read(t.path(), &mut |_| true).unwrap();
    let src = DirectionalSource::new(&cap);
    let (fit, _) = fit_source(
        &src,
        None,
        &ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .unwrap();
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let s = truth(col, row);
            let err = Vec3::from_array(fit.normal[i])
                .dot(s.frame.n)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            assert!(err < 1.0, "normal error {err} at ({col}, {row})");
            for c in 0..3 {
                assert!(
                    (fit.diffuse[i][c] - s.brdf.diffuse[c]).abs() < 0.01,
                    "{:?}",
                    fit.diffuse[i]
                );
            }
            assert!(
                (fit.sigma[i][0].ln() - 0.15f32.ln()).abs() < 0.1,
                "{:?}",
                fit.sigma[i]
            );
        }
    }
}

/// Simulates a 16 x 16 material of `family`, fits it and returns
/// (clean-pixel accuracy, MAD(measured, fit) / MAD(measured, ground truth)).
fn fit_family(
    family: svbrdf_inspector::sim::families::Family,
    seed: u64,
) -> (svbrdf_inspector::metrics::CleanAccuracy, f64) {
    use svbrdf_inspector::sim::families::generate;
    use svbrdf_inspector::sim::scanner::{ScanSettings, scan_material};
    let t = TempDir::new("ref-fit-family");
    let dir = t.path().join("mat0001");
    let maps = generate(family, 16, seed);
    scan_material(
        &dir,
        "mat0001",
        family,
        &maps,
        seed,
        &ScanSettings {
            lls: false,
            ..ScanSettings::default()
        },
        &mut |_| true,
    )
    .unwrap();
    let m = Material::load(&dir, LoadOptions::default(), &mut |_| true).unwrap();
    let (gt, _) = read_fit(&dir.join("fits/ground-truth")).unwrap();
    let src = ScannerSource::new(&m);
    let (fit, _) = fit_source(
        &src,
        None,
        &ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .unwrap();
    let acc = clean_accuracy(&src, &fit, &gt);
    let cmp_fit = compare_stacks(&m, Some(&fit), None, &|_| true).unwrap();
    let cmp_gt = compare_stacks(&m, Some(&gt), None, &|_| true).unwrap();
    let ratio =
        cmp_fit.measured_reference.unwrap().mad(1.0) / cmp_gt.measured_reference.unwrap().mad(1.0);
    println!(
        "{}: normal {:.3} deg, a_d MAE {:.4}, log sigma MAE {:.4}, MAD fit/GT {ratio:.3}",
        family.name(),
        acc.normal_deg,
        acc.diffuse_mae,
        acc.log_sigma_mae,
    );
    (acc, ratio)
}

/// The onyx: a coloured stone with a narrow lobe (sigma 0.02, seen by few
/// images). Its grey stage needs the colour-filtered pan images read as
/// luminance, its colour stage the grey images' luminance of the lobe (before
/// both, its MAD was 24x the ground truth's here), and its widths the isotropy
/// prior (ln sigma error 0.082 without).
#[test]
fn fits_a_coloured_narrow_lobe() {
    let (acc, ratio) = fit_family(svbrdf_inspector::sim::families::Family::Onyx, 7);
    assert!(acc.normal_deg < 1.0, "normal error {}", acc.normal_deg);
    assert!(acc.diffuse_mae < 0.005, "a_d MAE {}", acc.diffuse_mae);
    assert!(
        acc.log_sigma_mae < 0.2,
        "log sigma MAE {}",
        acc.log_sigma_mae
    );
    assert!(ratio <= 1.2, "MAD ratio {ratio}");
}

/// Brushed metal: a narrow anisotropic lobe (0.02 x 0.15) whose orientation lies
/// between the coarse grid's four alphas; the closed-form lobe estimate starts
/// LM at it (without that start, this material's MAD ratio is 5.0).
#[test]
fn fits_a_narrow_anisotropic_lobe_off_the_grid() {
    let (acc, ratio) = fit_family(svbrdf_inspector::sim::families::Family::BrushedMetal, 6);
    assert!(acc.normal_deg < 1.0, "normal error {}", acc.normal_deg);
    assert!(
        acc.log_sigma_mae < 0.1,
        "log sigma MAE {}",
        acc.log_sigma_mae
    );
    assert!(ratio <= 1.2, "MAD ratio {ratio}");
}

/// The gather's weights are docs/model.md#measurement-model's confidence with the visibility traced
/// towards each observation's own light: the per-LED visibility cache changes
/// none of them (checked against a fresh trace per observation, on a woven
/// material whose heightmap casts shadows).
#[test]
fn gathered_weights_match_a_trace_per_observation() {
    use svbrdf_inspector::fit::observations::{ObservationSource, PixelObs};
    use svbrdf_inspector::model::frame::geometric_normal;
    use svbrdf_inspector::model::visibility::HeightField;
    // Fine enough that the threads' relief casts shadows.
    const N: usize = 64;
    let t = TempDir::new("gather-vis");
    let dirs = simulate(t.path(), 1, N, 5, 0.01, false);
    let m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let src = ScannerSource::new(&m);
    let heights = src.height_map_mm();
    let (px, py) = (m.info.size_mm.0 / N as f32, m.info.size_mm.1 / N as f32);
    let field = HeightField::new(&heights, N, px, py);
    let mut obs = PixelObs::default();
    let (mut shadowed, mut checked) = (0, 0);
    for row in 0..N {
        for col in 0..N {
            src.gather(col, row, &mut obs);
            let n_g = geometric_normal(&heights, N, col, row, px, py);
            let expected = |l: Vec3, v: Vec3| {
                if field.visible(col, row, l) {
                    (n_g.dot(l) * n_g.dot(v)).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            };
            for o in &obs.grey {
                let e = expected(o.l, o.v);
                assert_eq!(o.weight, e, "pixel ({col}, {row})");
                shadowed += usize::from(e == 0.0 && n_g.dot(o.l) * n_g.dot(o.v) > 0.0);
                checked += 1;
            }
            for o in &obs.colour {
                let e = expected(o.l, o.v);
                for c in 0..3 {
                    if o.weight[c] > 0.0 || e == 0.0 {
                        assert_eq!(o.weight[c], e, "pixel ({col}, {row}), colour {c}");
                    }
                }
            }
        }
    }
    println!("{checked} grey observations, {shadowed} in cast shadows");
    assert!(shadowed > 0, "the test material casts no shadow");
}
