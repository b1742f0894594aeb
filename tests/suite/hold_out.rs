//! Issue 26.1: held-out observations. A fit with `--hold-out` never sees the
//! images its rule chooses (its result does not change when their values do),
//! records their names in `fit.json`, `eval` reports each pair over the fitted
//! and over the held-out observations in JSON and CSV, `batch fit` passes the
//! rule on and refits when it changes, and a rule naming what does not exist
//! is an error listing what does, with nothing written.

use crate::common::{TempDir, run, simulate};
use std::path::Path;
use svbrdf_inspector::fit::holdout::{HeldOut, HoldOutRule};
use svbrdf_inspector::io::observations::ObservationStack;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn fit_material(m: &Material) -> svbrdf_inspector::model::SvbrdfMaps {
    let source = svbrdf_inspector::fit::observations::ScannerSource::new(m);
    svbrdf_inspector::fit::reference::fit_source(
        &source,
        None,
        &svbrdf_inspector::fit::reference::ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .unwrap()
    .0
}

/// Every value of image `k` of `stack` set to `v`.
fn overwrite(stack: &mut ObservationStack, k: usize, v: f32) {
    for row in 0..stack.height() {
        stack.set_run(
            k,
            row,
            0,
            std::iter::repeat_n(half::f16::from_f32(v), stack.width()),
        );
    }
}

#[test]
fn a_held_out_image_does_not_change_the_fit() {
    let t = TempDir::new("holdout-blind");
    let dirs = simulate(t.path(), 1, 12, 21, 0.01, false);
    let rule: HoldOutRule = "every:5".parse().unwrap();
    let mut a = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let held_a = HeldOut::apply_to_material(&mut a, &rule).unwrap();
    // The same material with every held-out image replaced by nonsense.
    let mut b = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let pan = b.pan_names.len();
    let mut changed = 0;
    for (k, n) in b.pan_names.clone().iter().enumerate() {
        if held_a.images.contains(&n.to_string()) {
            overwrite(&mut b.pan, k, 7.5);
            changed += 1;
        }
    }
    for (k, n) in b.poly_names.clone().iter().enumerate() {
        let whole = svbrdf_inspector::io::image_name::ImageName { colour: None, ..*n };
        if held_a.images.contains(&whole.to_string()) {
            for c in 0..3 {
                overwrite(&mut b.poly, 3 * k + c, 7.5);
            }
            changed += 1;
        }
    }
    assert_eq!(changed, held_a.images.len());
    assert_eq!(held_a.of, pan + b.poly_names.len());
    assert_eq!(held_a.images.len(), held_a.of / 5);
    let held_b = HeldOut::apply_to_material(&mut b, &rule).unwrap();
    assert_eq!(held_a, held_b);
    let (fa, fb) = (fit_material(&a), fit_material(&b));
    assert!(
        fa.normal == fb.normal && fa.sigma == fb.sigma && fa.diffuse == fb.diffuse,
        "the held-out images' values reached the fit"
    );
    // Without the hold-out the nonsense does change it (so the check can fail).
    let mut c = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let k = b
        .pan_names
        .iter()
        .position(|n| held_a.images.contains(&n.to_string()))
        .unwrap();
    overwrite(&mut c.pan, k, 7.5);
    assert!(fit_material(&c).diffuse != fa.diffuse);
}

#[test]
fn fit_records_the_held_out_images_and_eval_splits_the_errors() {
    let t = TempDir::new("holdout-eval");
    let dirs = simulate(&t.path().join("set"), 1, 12, 22, 0.01, false);
    let set = t.path().join("set");
    let out = dirs[0].join("fits/reference");
    let (code, text) = run(&[
        "fit",
        "--material",
        s(&dirs[0]),
        "--out",
        s(&out),
        "--hold-out",
        "rotation:000",
    ]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("holding out"), "{text}");
    let held = svbrdf_inspector::fit::holdout::recorded(&out).expect("fit.json records it");
    assert_eq!(held.rule, "rotation:000");
    assert!(!held.images.is_empty() && held.images.len() < held.of);
    assert!(
        held.images.iter().all(|n| n.ends_with("_rot000")),
        "{held:?}"
    );
    let report = t.path().join("report/REPORT.json");
    let (code, text) = run(&["eval", "--set", s(&set), "--out", s(&report)]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("held out"), "{text}");
    let r: svbrdf_inspector::eval::Report =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let m = &r.materials[0];
    let h = m.held_out.as_ref().expect("the held-out split");
    assert_eq!(h.rules["reference"], "rotation:000");
    // Only the reference fit: every observation is fitted or held out.
    assert_eq!(
        h.observations_fitted + h.observations_held_out,
        m.observations
    );
    assert!(h.observations_held_out > 0 && h.observations_fitted > 0);
    let fitted = h.mad_fitted["measured_reference"];
    let held_out = h.mad_held_out["measured_reference"];
    println!(
        "MAD meas-ref fitted {fitted:.5}, held out {held_out:.5}, ratio {:.3}",
        held_out / fitted
    );
    assert!(fitted > 0.0 && held_out > 0.0);
    // The in-sample MAD is the observation-weighted mean of the two.
    let all = m.mad["measured_reference"];
    assert!(all > fitted.min(held_out) * 0.999 && all < fitted.max(held_out) * 1.001);
    let csv = std::fs::read_to_string(report.with_extension("csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let ratio: f64 = row[col("mad_held_out_ratio_measured_reference")]
        .parse()
        .unwrap();
    assert!((ratio - held_out / fitted).abs() < 1e-4 * ratio, "{ratio}");
    assert_eq!(
        row[col("observations_held_out")],
        h.observations_held_out.to_string()
    );
    // Figure 2 draws the held-out series on request, and titles the set by
    // its folder's name, not by where it lives on this machine.
    let svg = |p: &Path| std::fs::read_to_string(p.with_extension("figure2.svg")).unwrap();
    let plain = svg(&report);
    let dashed = t.path().join("report/DASHED.json");
    let (code, text) = run(&[
        "eval",
        "--set",
        s(&set),
        "--out",
        s(&dashed),
        "--held-out-series",
    ]);
    assert_eq!(code, 0, "{text}");
    let with = svg(&dashed);
    assert!(
        with.contains("held-out observations") && !plain.contains("held-out observations"),
        "with {} plain {}",
        with.contains("held-out observations"),
        plain.contains("held-out observations")
    );
    // The dashed series: more line pieces (a dashed line is drawn as its
    // dashes).
    // The dashed MEAS vs REF series: more shapes in its colour (one per
    // panel), and the noise floor's grey in both (the set has its truth).
    let orange = |svg: &str| svg.matches("fill=\"rgb(230,120,40)\"").count();
    assert!(
        orange(&with) > orange(&plain),
        "{} vs {}",
        orange(&with),
        orange(&plain)
    );
    assert!(plain.contains("fill=\"rgb(150,150,150)\"") && plain.contains("noise floor"));
    let parent = t.path().to_string_lossy().into_owned();
    assert!(
        !plain.contains(&parent) && plain.contains("Figure 2: set"),
        "the title"
    );
}

/// The failure ranking by prediction: materials ordered by their held-out
/// MEAS vs OURS error (MEAS vs REF without OURS), those without one last.
#[test]
fn materials_rank_by_held_out_error() {
    use svbrdf_inspector::eval::{HeldOutNumbers, MaterialReport, held_out_order};
    let material = |name: &str, held: Option<(&str, f64)>| MaterialReport {
        name: name.into(),
        observations: 1,
        normaliser: Some(1.0),
        mad: [("learned_reference".to_string(), 0.01)].into(),
        rmse: std::collections::BTreeMap::default(),
        params: std::collections::BTreeMap::default(),
        problems: Vec::new(),
        held_out: held.map(|(k, v)| HeldOutNumbers {
            mad_held_out: [(k.to_string(), v)].into(),
            ..HeldOutNumbers::default()
        }),
        uncertainty: std::collections::BTreeMap::default(),
        regions: None,
        lls: None,
        flip: std::collections::BTreeMap::default(),
        region: None,
    };
    let mut v = [
        material("a", Some(("measured_learned", 0.3))),
        material("b", None),
        material("c", Some(("measured_reference", 0.1))),
        material("d", Some(("measured_learned", 0.2))),
    ];
    v.sort_by(held_out_order);
    let names: Vec<&str> = v.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["c", "d", "a", "b"]);
}

#[test]
fn a_rule_naming_what_does_not_exist_is_an_error_and_writes_nothing() {
    let t = TempDir::new("holdout-bad");
    let dirs = simulate(t.path(), 1, 8, 23, 0.01, false);
    let out = dirs[0].join("fits/reference");
    for (rule, says) in [
        ("leds:999", "LEDs here:"),
        ("camera:cv09", "cameras here:"),
        ("rotation:007", "rotations here:"),
        ("every:1", "leaves nothing to fit"),
        ("sometimes:3", "expected every:N"),
    ] {
        let (code, text) = run(&[
            "fit",
            "--material",
            s(&dirs[0]),
            "--out",
            s(&out),
            "--hold-out",
            rule,
        ]);
        assert_ne!(code, 0, "{rule}: {text}");
        assert!(text.contains(says), "{rule}: {text}");
        assert!(!out.exists(), "{rule}: something was written");
    }
}

#[test]
fn batch_fit_passes_the_rule_on_and_refits_when_it_changes() {
    let t = TempDir::new("holdout-batch");
    let set = t.path().join("set");
    simulate(&set, 2, 8, 24, 0.01, false);
    let batch = |rule: &str| {
        let (code, text) = run(&["batch", "fit", "--set", s(&set), "--hold-out", rule]);
        assert_eq!(code, 0, "{text}");
        text
    };
    batch("every:3");
    for m in ["mat0001", "mat0002"] {
        let h =
            svbrdf_inspector::fit::holdout::recorded(&set.join(m).join("fits/reference")).unwrap();
        assert_eq!(h.rule, "every:3");
    }
    // The same rule: current, skipped; another rule: refitted.
    let text = batch("every:3");
    assert!(text.contains("2 current (skipped)"), "{text}");
    let text = batch("every:4");
    assert!(text.contains("holds out every:3"), "{text}");
    let h = svbrdf_inspector::fit::holdout::recorded(&set.join("mat0001/fits/reference")).unwrap();
    assert_eq!(h.rule, "every:4");
}
