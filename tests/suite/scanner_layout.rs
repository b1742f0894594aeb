//! The virtual scanner writes exactly the layout of docs/formats.md#scanner-layout, deterministically,
//! and our loader reads it back; the ground truth explains its own measurements
//! to noise level; the report's numbers behave.

use crate::common;

use common::{TempDir, simulate, tree_bytes};
use svbrdf_inspector::eval::{FitRoles, evaluate_material};
use svbrdf_inspector::io::FormatError;
use svbrdf_inspector::io::exr_io::{self, SampleKind};
use svbrdf_inspector::io::image_name::{ImageKind, ImageName};
use svbrdf_inspector::io::matv5::{self, MatValue};
use svbrdf_inspector::io::observations::is_valid;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material, MaterialFiles};

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let (a, b, c) = (
        TempDir::new("det-a"),
        TempDir::new("det-b"),
        TempDir::new("det-c"),
    );
    simulate(a.path(), 2, 12, 11, 0.01, true);
    simulate(b.path(), 2, 12, 11, 0.01, true);
    simulate(c.path(), 2, 12, 12, 0.01, true);
    let (ta, tb, tc) = (
        tree_bytes(a.path()),
        tree_bytes(b.path()),
        tree_bytes(c.path()),
    );
    assert_eq!(ta.len(), tb.len());
    for (x, y) in ta.iter().zip(&tb) {
        assert_eq!(x.0, y.0);
        assert!(
            x.1 == y.1,
            "{} differs between two runs with the same seed",
            x.0.display()
        );
    }
    let pan = |t: &[(std::path::PathBuf, Vec<u8>)]| {
        t.iter()
            .find(|(p, _)| p.ends_with("mat0001_pan.exr"))
            .unwrap()
            .1
            .clone()
    };
    assert_ne!(pan(&ta), pan(&tc));
}

#[test]
fn layout_names_counts_and_calibration_structs() {
    let d = TempDir::new("layout");
    let dirs = simulate(d.path(), 1, 16, 3, 0.01, true);
    let f = MaterialFiles::find(&dirs[0]).unwrap();
    assert_eq!(f.id, "mat0001");
    for (path, kind, count) in [
        (&f.pan, ImageKind::Pan, 388),
        (&f.poly, ImageKind::Poly, 300),
        (&f.lls, ImageKind::Lls, 280),
    ] {
        let info = exr_io::read_info(path).unwrap();
        let p = &info.parts[0];
        assert_eq!((p.width, p.height), (16, 16));
        assert_eq!(p.channels.len(), count, "{}", path.display());
        for c in &p.channels {
            assert_eq!(c.kind, SampleKind::F16, "{}", c.name);
            let n = ImageName::parse(&c.name).unwrap_or_else(|| panic!("{}", c.name));
            assert_eq!(n.kind, kind);
            assert_eq!(n.to_string(), c.name);
        }
    }
    assert!(
        exr_io::read_info(&f.lls).unwrap().parts[0]
            .channels
            .iter()
            .any(|c| c.name == "lls_cv01_lls05_la22.00_rot045")
    );
    let xyz = exr_io::read_info(&f.xyz).unwrap();
    assert_eq!(
        xyz.parts[0]
            .channels
            .iter()
            .map(|c| (c.name.as_str(), c.kind))
            .collect::<Vec<_>>(),
        vec![
            ("X", SampleKind::F32),
            ("Y", SampleKind::F32),
            ("Z", SampleKind::F32)
        ]
    );
    assert!(f.xyz_others.exists() && f.info.exists());
    let vars = matv5::parse(&std::fs::read(&f.calibration).unwrap()).unwrap();
    let names: Vec<&str> = vars.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "rot000",
            "rot045",
            "rot090",
            "rot135",
            "rot180",
            "llsAnglesDegrees",
            "poly2panIndices",
            "poly2panWeights"
        ]
    );
    let MatValue::Struct(fields) = &vars[0].1 else {
        panic!("rot000 is not a struct")
    };
    let fields: Vec<&str> = fields.iter().map(|(n, _)| n.as_str()).collect();
    let mut want: Vec<String> = (1..=24)
        .chain([26, 27, 28, 31, 32])
        .map(|k| format!("il{k:02}"))
        .collect();
    want.extend((1..=4).map(|k| format!("cv{k:02}")));
    want.push("llsCorners".into());
    assert_eq!(fields, want);
    assert!(f.fit_dir("ground-truth").join("fit.json").exists());
}

#[test]
fn loads_back_with_masking_shadows_and_lls() {
    let d = TempDir::new("load");
    let dirs = simulate(d.path(), 1, 48, 4, 0.01, true);
    let m = Material::load(
        &dirs[0],
        LoadOptions {
            measurements: true,
            lls: true,
        },
        &mut |_| true,
    )
    .unwrap();
    assert_eq!((m.width, m.height), (48, 48));
    assert_eq!(m.pan.images(), 388);
    assert_eq!(m.poly_names.len(), 100);
    assert_eq!(m.poly.images(), 300);
    assert_eq!(m.lls.images(), 280);
    assert_eq!(m.measurement_bytes(), 2 * 48 * 48 * (388 + 300 + 280));
    // The plain weave masks some pixels from the grazing camera (-1), never the top one.
    let mut invalid_grazing = 0;
    let mut invalid_top = 0;
    for (k, n) in m.pan_names.iter().enumerate() {
        for row in 0..48 {
            for col in 0..48 {
                if !is_valid(m.pan.get(k, col, row)) {
                    if n.camera == 4 {
                        invalid_grazing += 1;
                    }
                    if n.camera == 1 {
                        invalid_top += 1;
                    }
                }
            }
        }
    }
    assert!(invalid_grazing > 0, "no masking at 67.5 degrees");
    assert_eq!(invalid_top, 0);
    // Filtered-LED pan images carry the filter's weights, white ones luminance.
    let k = m
        .pan_names
        .iter()
        .position(|n| n.led() == Some(26))
        .unwrap();
    assert_eq!(
        m.pan_weights[k],
        svbrdf_inspector::sim::rig::FILTER_WEIGHTS[0]
    );
    let k = m.pan_names.iter().position(|n| n.led() == Some(9)).unwrap();
    assert_eq!(
        m.pan_weights[k],
        svbrdf_inspector::model::measurement::LUMINANCE_WEIGHTS
    );
}

#[test]
fn ground_truth_explains_its_measurements_to_noise_level() {
    let (lo, hi) = (TempDir::new("noise-lo"), TempDir::new("noise-hi"));
    let a = simulate(lo.path(), 1, 24, 9, 0.01, false);
    let b = simulate(hi.path(), 1, 24, 9, 0.04, false);
    let roles = FitRoles {
        reference: "ground-truth".into(),
        learned: "ground-truth".into(),
    };
    let ra = evaluate_material(&a[0], &roles, &|_| true).unwrap();
    let rb = evaluate_material(&b[0], &roles, &|_| true).unwrap();
    let (ma, mb) = (ra.mad["measured_reference"], rb.mad["measured_reference"]);
    println!("MAD at 1 % noise {ma:.5}, at 4 % noise {mb:.5}");
    assert!(ma > 0.0 && ma < 0.05, "{ma}");
    assert!(mb > 1.8 * ma, "{mb} vs {ma}: MAD must follow the noise");
    // A fit against itself gives exactly 0.
    assert_eq!(ra.mad["learned_reference"], 0.0);
    assert_eq!(ra.rmse["learned_reference"], 0.0);
    let p = ra.params["learned_vs_reference"];
    assert!(
        p.diffuse_mae == 0.0
            && p.log_sigma_mae == 0.0
            && p.normal_deg < 1e-2
            && p.anisotropy_deg == 0.0,
        "{p:?}"
    );
    assert!(ra.rmse["measured_reference"] >= ma);
}

#[test]
fn refuses_to_simulate_over_measurements() {
    let d = TempDir::new("refuse");
    simulate(d.path(), 1, 8, 1, 0.01, false);
    let before = tree_bytes(d.path());
    let spec = svbrdf_inspector::sim::SetSpec {
        materials: 1,
        size: 8,
        seed: 2,
        ..Default::default()
    };
    let err =
        svbrdf_inspector::sim::simulate_set(d.path(), &spec, &mut |_, _, _| true).unwrap_err();
    assert!(
        matches!(err, FormatError::OutputRefused { .. })
            && err.to_string().contains("other settings"),
        "{err}"
    );
    assert_eq!(tree_bytes(d.path()), before, "inputs were touched");
}

#[test]
fn set_report_sorts_by_learned_vs_reference_and_omits_missing_pairs() {
    use svbrdf_inspector::eval::{evaluate_set, to_csv, write_report};
    use svbrdf_inspector::io::maps_folder::{read_fit, write_fit};
    let d = TempDir::new("report");
    let dirs = simulate(d.path(), 3, 10, 17, 0.01, false);
    // mat0001: learned = truth with sigma doubled (worse); mat0002: learned = truth
    // (perfect); mat0003: no learned fit at all.
    for (k, scale) in [(0usize, 2.0f32), (1, 1.0)] {
        let (mut maps, json) = read_fit(&dirs[k].join("fits/ground-truth")).unwrap();
        for s in &mut maps.sigma {
            *s = [(s[0] * scale).min(1.0), (s[1] * scale).min(1.0)];
        }
        write_fit(&dirs[k].join("fits/learned"), &maps, &json.producer).unwrap();
    }
    let roles = FitRoles {
        reference: "ground-truth".into(),
        learned: "learned".into(),
    };
    let report = evaluate_set(d.path(), &roles, &|_, _, _| true).unwrap();
    let order: Vec<&str> = report.materials.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(order, ["mat0002", "mat0001", "mat0003"]);
    assert_eq!(report.materials[0].mad["learned_reference"], 0.0);
    assert!(report.materials[1].mad["learned_reference"] > 0.001);
    let last = &report.materials[2];
    assert!(
        !last.mad.contains_key("learned_reference") && !last.mad.contains_key("measured_learned")
    );
    assert!(last.mad.contains_key("measured_reference"));
    let csv = to_csv(&report);
    let row3 = csv.lines().nth(3).unwrap();
    assert!(
        row3.starts_with("mat0003,") && row3.contains(",,"),
        "{row3}"
    );
    let out = d.path().join("report.json");
    let csv_path = write_report(
        &report,
        &out,
        &svbrdf_inspector::io::output::OutputOptions::default(),
    )
    .unwrap();
    let back: svbrdf_inspector::eval::Report =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(back, report);
    assert_eq!(std::fs::read_to_string(csv_path).unwrap(), csv);
}
