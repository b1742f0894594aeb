//! Issue 26.2: the linear-light-source images as a test no fit uses. The LLS
//! renderer (`model::bar`, through `Observation::predict`) reproduces the
//! simulator's LLS images of the ground truth on a noise-free set, `eval`
//! reports an LLS column per material (JSON, CSV, printed table), and an LLS
//! file whose channels disagree with the calibration's angles is a typed
//! error naming the file.

use crate::common::{TempDir, run};
use std::path::Path;
use svbrdf_inspector::io::observations::is_valid;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::sim::{ScanSettings, SetSpec, simulate_set};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn noise_free(dir: &Path, size: usize, seed: u64) -> Vec<std::path::PathBuf> {
    let spec = SetSpec {
        materials: 1,
        size,
        seed,
        settings: ScanSettings {
            noise: 0.0,
            // A cast shadow takes nothing away: the renderer has none.
            shadow_residual: 1.0,
            lls: true,
            ..ScanSettings::default()
        },
        ..SetSpec::default()
    };
    simulate_set(dir, &spec, &mut |_, _, _| true).unwrap()
}

#[test]
fn the_lls_renderer_reproduces_the_simulators_lls_images() {
    let t = TempDir::new("lls-sim");
    let dirs = noise_free(t.path(), 20, 41);
    let m = Material::load(&dirs[0], LoadOptions::with_lls(), &mut |_| true).unwrap();
    let lls = svbrdf_inspector::rerender::lls_observations(&m);
    assert_eq!(lls.len(), 280, "every LLS image of the layout");
    // Without --saturation nothing says it clipped.
    let info = svbrdf_inspector::io::exr_io::read_info(&m.files.pan).unwrap();
    assert_eq!(info.parts[0].clip_level, None);
    assert_eq!(m.pan_clipped.count(), 0);
    assert!(
        svbrdf_inspector::rerender::observations(&m)
            .iter()
            .all(|o| !o.geometry.is_bar())
    );
    let truth =
        svbrdf_inspector::io::fits::read_any_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let n = m.width * m.height;
    let (mut measured, mut rendered) = (vec![0.0; n], vec![0.0; n]);
    let (mut worst, mut sum, mut count) = (0.0f64, 0.0f64, 0u64);
    for img in &lls {
        img.values_into(&m, &mut measured);
        svbrdf_inspector::rerender::render_observation(
            &truth,
            &m.xyz_mm,
            &img.geometry,
            &mut rendered,
        );
        for (a, b) in measured.iter().zip(&rendered) {
            if !is_valid(half::f16::from_f32(*a)) || *b < 0.0 || *a < 0.02 {
                continue;
            }
            let rel = f64::from((a - b).abs() / a);
            worst = worst.max(rel);
            sum += rel;
            count += 1;
        }
    }
    let mean = sum / count as f64;
    println!(
        "LLS render vs simulator, {count} values: max relative error {worst:.2e}, mean {mean:.2e}"
    );
    assert!(count > 50_000, "{count}");
    // Half-float storage of the images and of the truth's maps is all that
    // separates them.
    assert!(mean < 5e-4 && worst < 2e-3, "mean {mean}, max {worst}");
}

#[test]
fn eval_reports_the_lls_images_as_never_fitted() {
    let t = TempDir::new("lls-eval");
    let set = t.path().join("set");
    let spec = SetSpec {
        materials: 1,
        size: 12,
        seed: 42,
        settings: ScanSettings {
            lls: true,
            ..ScanSettings::default()
        },
        ..SetSpec::default()
    };
    let dirs = simulate_set(&set, &spec, &mut |_, _, _| true).unwrap();
    let out = dirs[0].join("fits/reference");
    let (code, text) = run(&["fit", "--material", s(&dirs[0]), "--out", s(&out)]);
    assert_eq!(code, 0, "{text}");
    let report = t.path().join("report/REPORT.json");
    let (code, text) = run(&["eval", "--set", s(&set), "--out", s(&report)]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("LLS (never fitted)"), "{text}");
    let r: svbrdf_inspector::eval::Report =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let m = &r.materials[0];
    let l = m.lls.as_ref().expect("the LLS numbers");
    assert!(l.observations > 280 * 100, "{}", l.observations);
    let (lit, lls) = (m.mad["measured_reference"], l.mad["measured_reference"]);
    println!("MAD meas-ref point-lit {lit:.5}, LLS {lls:.5}");
    assert!(lls.is_finite() && lls > 0.0);
    // A fit that predicts misses the LLS images by little more than its inputs.
    assert!(lls < 3.0 * lit, "{lls} vs {lit}");
    // And by little more than the measurements miss the truth under the bar.
    let floor = l.mad[svbrdf_inspector::eval::NOISE_FLOOR];
    println!("LLS noise floor {floor:.5}");
    assert!(floor > 0.0 && lls < 1.5 * floor, "{lls} vs floor {floor}");
    let csv = std::fs::read_to_string(report.with_extension("csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let v: f64 = row[col("mad_lls_measured_reference")].parse().unwrap();
    assert!((v - lls).abs() < 1e-5 * lls);
    assert_eq!(row[col("observations_lls")], l.observations.to_string());
}

#[test]
fn an_lls_file_that_disagrees_with_the_calibration_is_an_error_naming_it() {
    let t = TempDir::new("lls-bad");
    let dirs = noise_free(t.path(), 8, 43);
    let files = svbrdf_inspector::io::ubofab::MaterialFiles::find(&dirs[0]).unwrap();
    let mut cal = svbrdf_inspector::io::calibration::Calibration::read(&files.calibration).unwrap();
    cal.lls_angles_deg[3] += 1.5;
    std::fs::remove_file(&files.calibration).unwrap();
    cal.write(&files.calibration).unwrap();
    let e = Material::load(&dirs[0], LoadOptions::with_lls(), &mut |_| true).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("_lls.exr") && text.contains("llsAnglesDegrees"),
        "{text}"
    );
    // Without the LLS images the material still loads.
    Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
}

/// Where the set has its truth, `eval` reports the noise floor: MEAS vs GT
/// re-rendered (JSON key `measured_ground_truth`, CSV columns), what no fit
/// can be expected to beat. Noise-free and shadow-free, it is half-float
/// rounding; with 5 % sensor noise it is about that noise.
#[test]
fn eval_reports_the_noise_floor_where_the_truth_is_known() {
    let t = TempDir::new("noise-floor");
    let floor = |noise: f32, name: &str| {
        let set = t.path().join(name);
        let spec = SetSpec {
            materials: 1,
            size: 10,
            seed: 44,
            settings: ScanSettings {
                noise,
                shadow_residual: 1.0,
                lls: false,
                ..ScanSettings::default()
            },
            ..SetSpec::default()
        };
        simulate_set(&set, &spec, &mut |_, _, _| true).unwrap();
        let report = t.path().join(format!("{name}-report/REPORT.json"));
        let (code, text) = run(&[
            "eval",
            "--set",
            s(&set),
            "--reference",
            "ground-truth",
            "--out",
            s(&report),
        ]);
        assert_eq!(code, 0, "{text}");
        let r: svbrdf_inspector::eval::Report =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        let csv = std::fs::read_to_string(report.with_extension("csv")).unwrap();
        assert!(
            csv.lines()
                .next()
                .unwrap()
                .contains("mad_measured_ground_truth")
        );
        r.materials[0].mad[svbrdf_inspector::eval::NOISE_FLOOR]
    };
    let (clean, noisy) = (floor(0.0, "clean"), floor(0.05, "noisy"));
    println!("noise floor (MAD / N): noise-free {clean:.2e}, 5 % noise {noisy:.2e}");
    assert!(clean < 2e-3, "{clean}");
    assert!(noisy > 10.0 * clean && noisy > 0.01, "{noisy}");
}
