//! Issue 27: the reference fit's per-pixel uncertainty (the sandwich
//! covariance of its grey stage, docs/fitting.md#uncertainty) is written with
//! the fit, read back, and calibrated against the simulator's truth: on Ward
//! truth, pooled over the woven and knitted families, the fraction of clean
//! pixels whose true ln sigma_x, ln sigma_y, a_s x F0, a_d, F0 and anisotropy
//! angle lie within 1 and 2 predicted standard deviations stays in the goal band
//! (60-76 % and 90-98 %); the normal's cone (its larger axis) is never
//! overconfident. Every family's numbers are printed.

use crate::common::{TempDir, run, simulate};
use svbrdf_inspector::fit::accuracy::{Coverage, uncertainty_coverage};
use svbrdf_inspector::fit::observations::ScannerSource;
use svbrdf_inspector::fit::reference::{ReferenceSettings, fit_source};
use svbrdf_inspector::io::maps_folder::read_fit;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::model::maps::ParamSigma;

#[test]
fn error_bars_cover_the_truth_as_often_as_they_say() {
    let t = TempDir::new("uncertainty");
    let dirs = simulate(t.path(), 9, 24, 11, 0.01, false);
    let mut fabrics = Coverage::default();
    // The colour solve's a_d and a_s F0 over the fabrics: hits within 1 and 2
    // sd, values.
    let mut colour_hits = [[0.0f64; 2]; 2];
    let mut colour_values = 0usize;
    let model =
        svbrdf_inspector::learned::LearnedModel::shipped(svbrdf_inspector::learned::Variant::Patch)
            .unwrap();
    for d in &dirs {
        let m = Material::load(d, LoadOptions::default(), &mut |_| true).unwrap();
        let src = ScannerSource::new(&m);
        let (fit, _) = fit_source(
            &src,
            None,
            &ReferenceSettings::default(),
            &|_| true,
            &|_| {},
        )
        .unwrap();
        let (truth, _) = read_fit(&d.join("fits/ground-truth")).unwrap();
        let c = uncertainty_coverage(&src, &fit, &truth).unwrap();
        let (colour, values) =
            svbrdf_inspector::fit::accuracy::colour_coverage(&src, &fit, &truth).unwrap();
        println!(
            "{:<45} colour solve: a_d within 1/2 sd {:.0}/{:.0} %, a_s F0 {:.0}/{:.0} % ({values} values)",
            m.info.name,
            100.0 * colour[0].0,
            100.0 * colour[0].1,
            100.0 * colour[1].0,
            100.0 * colour[1].1
        );
        // The learned fit's (from its polish on a subset): reported.
        let tokens = svbrdf_inspector::learned::tokens::TokenSource::new(&m);
        let (learned, _) =
            svbrdf_inspector::learned::infer::fit_learned(&tokens, &model, &mut |_, _| true)
                .unwrap();
        let lc = uncertainty_coverage(&src, &learned, &truth).unwrap();
        println!(
            "{:<45} OURS: within 1 sigma {:?}, 2 sigma {:?}",
            m.info.name,
            lc.within_1.map(|x| (x * 100.0).round()),
            lc.within_2.map(|x| (x * 100.0).round())
        );
        println!(
            "{:<45} {} px; within 1 sigma {:?}, 2 sigma {:?} ({:?})",
            m.info.name,
            c.pixels,
            c.within_1.map(|x| (x * 100.0).round()),
            c.within_2.map(|x| (x * 100.0).round()),
            ParamSigma::NAMES
        );
        let fabric = ["weave", "twill", "satin", "knit"]
            .iter()
            .any(|f| m.info.name.contains(f));
        if fabric {
            for (k, (one, two)) in colour.iter().enumerate() {
                colour_hits[k][0] += one * values as f64;
                colour_hits[k][1] += two * values as f64;
            }
            colour_values += values;
            let n = (fabrics.pixels + c.pixels) as f64;
            for k in 0..7 {
                fabrics.within_1[k] = (fabrics.within_1[k] * fabrics.pixels as f64
                    + c.within_1[k] * c.pixels as f64)
                    / n;
                fabrics.within_2[k] = (fabrics.within_2[k] * fabrics.pixels as f64
                    + c.within_2[k] * c.pixels as f64)
                    / n;
            }
            fabrics.pixels += c.pixels;
        }
    }
    println!(
        "fabrics pooled: {} px; 1 sigma {:?}, 2 sigma {:?}",
        fabrics.pixels,
        fabrics.within_1.map(|x| (x * 1000.0).round() / 10.0),
        fabrics.within_2.map(|x| (x * 1000.0).round() / 10.0)
    );
    assert!(fabrics.pixels > 1500, "{}", fabrics.pixels);
    for (k, name) in ["a_d (colour)", "a_s F0 (colour)"].iter().enumerate() {
        let (one, two) = (
            colour_hits[k][0] / colour_values as f64,
            colour_hits[k][1] / colour_values as f64,
        );
        println!("fabrics pooled, {name}: within 1 sd {one:.3}, 2 sd {two:.3}");
        assert!(
            (0.60..=0.76).contains(&one) && (0.90..=0.98).contains(&two),
            "{name}: within 1 sigma {one}, 2 sigma {two}"
        );
    }
    for (k, name) in ParamSigma::NAMES.iter().enumerate() {
        let (one, two) = (fabrics.within_1[k], fabrics.within_2[k]);
        match *name {
            "normal_deg" => assert!(one >= 0.60 && two >= 0.90, "{name}: {one} {two}"),
            _ => assert!(
                (0.60..=0.76).contains(&one) && (0.90..=0.98).contains(&two),
                "{name}: within 1 sigma {one}, 2 sigma {two}"
            ),
        }
    }
}

#[test]
fn the_uncertainty_is_written_with_the_fit_and_read_back() {
    let t = TempDir::new("uncertainty-file");
    let dirs = simulate(t.path(), 1, 12, 12, 0.01, false);
    let out = dirs[0].join("fits/reference");
    let (code, text) = run(&[
        "fit",
        "--material",
        dirs[0].to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    assert!(out.join("uncertainty.exr").is_file());
    let (fit, json) = read_fit(&out).unwrap();
    assert_eq!(json.maps["uncertainty"], "uncertainty.exr");
    let u = fit.uncertainty.clone().expect("the uncertainty maps");
    assert_eq!(u.len(), 144);
    // Finite, within their caps, and informative where the fit is full.
    let cap = ParamSigma::CAP.to_array();
    for s in &u {
        for (v, c) in s.to_array().iter().zip(cap) {
            assert!(v.is_finite() && *v >= 0.0 && *v <= c, "{s:?}");
        }
    }
    // The colour solve's error bars beside them, read back as written.
    assert_eq!(json.maps["colour_uncertainty"], "colour_uncertainty.exr");
    let cu = fit
        .colour_uncertainty
        .clone()
        .expect("the colour uncertainty");
    assert!(
        cu.len() == 144
            && cu
                .iter()
                .flatten()
                .all(|v| v.is_finite() && (0.0..=1.0).contains(v))
    );
    assert!(
        cu.iter().filter(|c| c[1] < 0.05).count() > 72,
        "a_d known to 0.05"
    );
    // A colour uncertainty of another size is an error naming its file.
    let copy = t.path().join("copy");
    std::fs::create_dir_all(&copy).unwrap();
    for e in std::fs::read_dir(&out).unwrap().flatten() {
        std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
    }
    svbrdf_inspector::io::exr_io::write_planes(
        &copy.join("colour_uncertainty.exr"),
        6,
        6,
        &svbrdf_inspector::model::maps::COLOUR_SIGMA_NAMES
            .map(svbrdf_inspector::io::exr_io::ChannelSpec::half),
        &vec![vec![0.1; 36]; 6],
    )
    .unwrap();
    let e = read_fit(&copy).unwrap_err().to_string();
    assert!(e.contains("colour_uncertainty.exr"), "{e}");
    let informative = u.iter().filter(|s| s.normal_deg < 5.0).count();
    assert!(
        informative > 72,
        "{informative} of 144 pixels know their normal to 5 degrees"
    );
    // eval reports each sd's median and 95th percentile, in JSON and CSV, and
    // with a learned fit beside it the ranking's regions by their error bars.
    let (code, text) = run(&[
        "fit",
        "--method",
        "learned",
        "--material",
        dirs[0].to_str().unwrap(),
        "--out",
        dirs[0].join("fits/learned").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    let report = t.path().join("r/REPORT.json");
    let (code, text) = run(&[
        "eval",
        "--set",
        t.path().to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    let r: svbrdf_inspector::eval::Report =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let s = &r.materials[0].uncertainty["reference"]["normal_deg"];
    assert!(s[0] > 0.0 && s[0] <= s[1], "{s:?}");
    // The learned fit's polish carries error bars too.
    assert!(r.materials[0].uncertainty.contains_key("learned"));
    let regions = r.materials[0].regions.expect("region counts");
    assert_eq!(regions.total, 16);
    assert!(regions.ref_unsure + regions.within_error <= 2 * regions.total);
    let csv = std::fs::read_to_string(report.with_extension("csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = head
        .iter()
        .position(|h| *h == "reference_sd_normal_deg_median")
        .unwrap();
    assert!((row[col].parse::<f64>().unwrap() - s[0]).abs() < 1e-6 * s[0]);
    // A fit without one (the ground truth) reads as before.
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    assert!(gt.uncertainty.is_none());
    // Damaged: NaN in the file is a typed error naming it.
    let mut bad = fit.clone();
    bad.uncertainty = Some(vec![
        ParamSigma {
            normal_deg: f32::NAN,
            ..ParamSigma::CAP
        };
        144
    ]);
    let e = bad.check().unwrap_err().to_string();
    assert!(e.contains("uncertainty"), "{e}");
}

/// On truths that are not our model (GGX, and sheen over GGX) the error bars
/// only propagate the noise, so they cover the truth less often than they say
/// (docs/fitting.md#uncertainty reports how far). Only the normal and a_d
/// are the same quantity in both models, and a_d is biased (Ward's a_d takes
/// up the other lobe's energy), so it is printed; the normal's coverage is
/// held at the level measured (pooled over the fabrics, GGX 51 / 80 %,
/// sheen 47 / 66 % within 1 / 2 sd), so a change that makes it more
/// overconfident fails.
#[test]
fn error_bars_on_truths_that_are_not_our_model_are_reported() {
    use svbrdf_inspector::sim::scanner::{ScanSettings, ScanTruth};
    use svbrdf_inspector::sim::{SetSpec, simulate_set};
    let t = TempDir::new("uncertainty-not-ward");
    let spec = |truth| SetSpec {
        materials: 4,
        size: 24,
        seed: 11,
        settings: ScanSettings {
            noise: 0.01,
            lls: false,
            truth,
            ..ScanSettings::default()
        },
        ..SetSpec::default()
    };
    // A set that is not of our model has no ground-truth fit; the same set
    // simulated with Ward truth has the maps its normals and a_d came from.
    let ward = simulate_set(
        &t.path().join("ward"),
        &spec(ScanTruth::Ward),
        &mut |_, _, _| true,
    )
    .unwrap();
    for (name, truth) in [("ggx", ScanTruth::Ggx), ("sheen", ScanTruth::Sheen)] {
        let dirs = simulate_set(&t.path().join(name), &spec(truth), &mut |_, _, _| true).unwrap();
        let (mut pixels, mut normal, mut diffuse) = (0usize, [0.0f64; 2], [0.0f64; 2]);
        for (d, w) in dirs.iter().zip(&ward) {
            let m = Material::load(d, LoadOptions::default(), &mut |_| true).unwrap();
            let src = ScannerSource::new(&m);
            let (fit, _) = fit_source(
                &src,
                None,
                &ReferenceSettings::default(),
                &|_| true,
                &|_| {},
            )
            .unwrap();
            let (truth, _) = read_fit(&w.join("fits/ground-truth")).unwrap();
            let c = uncertainty_coverage(&src, &fit, &truth).unwrap();
            println!(
                "{name} truth, {:<30} {} px: normal within 1/2 sd {:.0}/{:.0} %, a_d {:.0}/{:.0} %",
                m.info.name,
                c.pixels,
                100.0 * c.within_1[0],
                100.0 * c.within_2[0],
                100.0 * c.within_1[4],
                100.0 * c.within_2[4]
            );
            let n = c.pixels as f64;
            for k in 0..2 {
                normal[k] += n * [c.within_1[0], c.within_2[0]][k];
                diffuse[k] += n * [c.within_1[4], c.within_2[4]][k];
            }
            pixels += c.pixels;
        }
        let p = pixels.max(1) as f64;
        let (normal, diffuse) = (normal.map(|x| x / p), diffuse.map(|x| x / p));
        println!(
            "{name} truth, pooled ({pixels} px): normal {:.1}/{:.1} %, a_d {:.1}/{:.1} %",
            100.0 * normal[0],
            100.0 * normal[1],
            100.0 * diffuse[0],
            100.0 * diffuse[1]
        );
        assert!(pixels > 1000, "{pixels}");
        let floor = if truth == ScanTruth::Ggx {
            [0.46, 0.75]
        } else {
            [0.42, 0.61]
        };
        assert!(
            normal[0] >= floor[0] && normal[1] >= floor[1],
            "{name}: the normal within 1 / 2 sd {normal:?}, below {floor:?}"
        );
    }
}
