//! Issue 26.3: clipped samples are lower bounds. A simulated scan with
//! `--saturation` marks its clipped samples (the `clipLevel` attribute), a
//! PNG capture its samples at the sensor's maximum; both fits use them as
//! one-sided residuals, so their predictions reach the clip level where a
//! highlight clipped, and the parameters where samples clipped come out
//! closer to the truth than when those samples are dropped. Each case is
//! fitted twice on the same measurements: with the lower bounds, and with
//! them forgotten (what the fits did before).

use crate::common::TempDir;
use std::path::{Path, PathBuf};
use svbrdf_inspector::fit::accuracy::clipped_reached;
use svbrdf_inspector::fit::observations::{
    DirectionalSource, ObservationSource, PixelObs, ScannerSource,
};
use svbrdf_inspector::fit::reference::{ReferenceSettings, fit_source};
use svbrdf_inspector::io::clipped::ClippedSamples;
use svbrdf_inspector::io::directional::DirectionalCapture;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::metrics::{normal_errors, param_errors_where};
use svbrdf_inspector::model::{SvbrdfMaps, Vec3};
use svbrdf_inspector::sim::capture::{CaptureSpec, ground_truth, write_capture};
use svbrdf_inspector::sim::scanner::{ScanSettings, ScanTruth};
use svbrdf_inspector::sim::truth::TruthBrdf;
use svbrdf_inspector::sim::{SetSpec, simulate_set};

fn scan(dir: &Path, truth: ScanTruth, saturation: f32, size: usize, seed: u64) -> PathBuf {
    simulate(dir, truth, Some(saturation), None, size, seed)
}

/// One simulated material; `noise` replaces the default sensor noise.
fn simulate(
    dir: &Path,
    truth: ScanTruth,
    saturation: Option<f32>,
    noise: Option<f32>,
    size: usize,
    seed: u64,
) -> PathBuf {
    let defaults = ScanSettings::default();
    let spec = SetSpec {
        materials: 1,
        size,
        seed,
        settings: ScanSettings {
            truth,
            saturation,
            lls: false,
            noise: noise.unwrap_or(defaults.noise),
            ..defaults
        },
        ..SetSpec::default()
    };
    simulate_set(dir, &spec, &mut |_, _, _| true).unwrap()[0].clone()
}

/// The share of `clipped`'s clipped samples (grey and colour channels, as
/// [`clipped_reached`] counts them) whose noise-free value reaches the level:
/// `clean` is the same material simulated without noise and without
/// clipping, its samples matched by their light and view. A sample also
/// clips where noise lifts a truth just below the level above it, so even
/// the truth itself does not reach every level: this is the ceiling a fit
/// can reach without being pulled above its own data.
fn truth_reach(clipped: &Material, clean: &Material) -> f64 {
    let (a, b) = (ScannerSource::new(clipped), ScannerSource::new(clean));
    let (mut pa, mut pb) = (PixelObs::default(), PixelObs::default());
    let same = |o: (Vec3, Vec3), t: (Vec3, Vec3)| {
        (o.0 - t.0).length() < 1e-5 && (o.1 - t.1).length() < 1e-5
    };
    let (mut reached, mut all) = (0u64, 0u64);
    for y in 0..a.height() {
        for x in 0..a.width() {
            a.gather(x, y, &mut pa);
            b.gather(x, y, &mut pb);
            for o in pa.grey.iter().filter(|o| o.clipped) {
                let t = pb.grey.iter().find(|t| same((o.l, o.v), (t.l, t.v)));
                let t = t.expect("the clean twin has every sample");
                all += 1;
                reached += u64::from(t.value >= o.value);
            }
            for o in pa.colour.iter().filter(|o| o.clipped.contains(&true)) {
                let t = pb.colour.iter().find(|t| same((o.l, o.v), (t.l, t.v)));
                let t = t.expect("the clean twin has every sample");
                for c in (0..3).filter(|&c| o.clipped[c]) {
                    all += 1;
                    reached += u64::from(t.rgb[c] >= o.rgb[c]);
                }
            }
        }
    }
    reached as f64 / all.max(1) as f64
}

fn fit(source: &dyn ObservationSource) -> SvbrdfMaps {
    fit_source(
        source,
        None,
        &ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .unwrap()
    .0
}

/// The pixels with at least one clipped grey sample.
fn clipped_pixels(source: &dyn ObservationSource) -> Vec<bool> {
    let (w, h) = (source.width(), source.height());
    let mut px = PixelObs::default();
    (0..w * h)
        .map(|i| {
            source.gather(i % w, i / w, &mut px);
            px.grey.iter().any(|o| o.clipped)
        })
        .collect()
}

/// What one case measured, with the lower bounds and with them dropped.
#[derive(Debug)]
struct Case {
    /// Share of the clipped samples whose prediction reaches the level.
    reached: [f64; 2],
    /// The same within 2 % of the level (twice the sensor noise).
    reached_2pct: [f64; 2],
    /// Mean normal error (deg) over the pixels with a clipped sample.
    normal_deg: [f64; 2],
    /// Where the truth is Ward: MAE of a_s F0 and of ln sigma there.
    specular_mae: Option<[f64; 2]>,
    log_sigma_mae: Option<[f64; 2]>,
}

/// Fits `with` (its clipped samples as lower bounds) and `without` (the same
/// measurements, clipped samples dropped), both judged against the bounds of
/// `with`; `truth` holds the true normals (and the true Ward maps where
/// `ward`).
fn compare(
    with: &dyn ObservationSource,
    without: &dyn ObservationSource,
    truth: &SvbrdfMaps,
    ward: bool,
) -> Case {
    let fits = [fit(with), fit(without)];
    let at = clipped_pixels(with);
    assert!(at.iter().any(|&c| c), "nothing clipped");
    let both = |f: &dyn Fn(&SvbrdfMaps) -> f64| [f(&fits[0]), f(&fits[1])];
    let normal = |f: &SvbrdfMaps| {
        normal_errors(&truth.normal, &f.normal, &at, f.validity.as_deref())
            .all
            .mean_deg
            .unwrap()
    };
    let params = |f: &SvbrdfMaps| param_errors_where(f, truth, Some(&at)).unwrap();
    Case {
        reached: both(&|f| clipped_reached(with, f, 0.0).fraction()),
        reached_2pct: both(&|f| clipped_reached(with, f, 0.02).fraction()),
        normal_deg: both(&normal),
        specular_mae: ward.then(|| both(&|f| params(f).specular_mae)),
        log_sigma_mae: ward.then(|| both(&|f| params(f).log_sigma_mae)),
    }
}

fn report(name: &str, clipped: usize, c: &Case) {
    let pct = |x: f64| 100.0 * x;
    let mut line = format!(
        "{name}: {clipped} clipped samples; reached {:.1} % (dropped {:.1} %), within 2 %: {:.1} % ({:.1} %); at those pixels normal {:.3} deg ({:.3})",
        pct(c.reached[0]),
        pct(c.reached[1]),
        pct(c.reached_2pct[0]),
        pct(c.reached_2pct[1]),
        c.normal_deg[0],
        c.normal_deg[1]
    );
    if let (Some([s0, s1]), Some([l0, l1])) = (c.specular_mae, c.log_sigma_mae) {
        use std::fmt::Write as _;
        let _ = write!(
            line,
            ", a_s F0 MAE {s0:.4} ({s1:.4}), ln sigma MAE {l0:.4} ({l1:.4})"
        );
    }
    println!("{line}");
}

#[test]
fn a_weave_whose_highlights_clip_is_fitted_to_reach_them() {
    let t = TempDir::new("clipped-weave");
    for (name, truth) in [
        ("ward", ScanTruth::Ward),
        ("ggx", ScanTruth::Ggx),
        ("sheen", ScanTruth::Sheen),
    ] {
        // At 0.6 about a fifth of the pan samples clip: every highlight, and
        // the brightest threads' diffuse light.
        let dir = scan(&t.path().join(name), truth, 0.6, 20, 61);
        let m = Material::load(&dir, LoadOptions::default(), &mut |_| true).unwrap();
        // The files say where they clipped, in their headers.
        for f in [&m.files.pan, &m.files.poly] {
            let info = svbrdf_inspector::io::exr_io::read_info(f).unwrap();
            assert_eq!(info.parts[0].clip_level, Some(0.6), "{}", f.display());
        }
        let mut dropped = m.clone();
        dropped.pan_clipped = ClippedSamples::none();
        dropped.poly_clipped = ClippedSamples::none();
        let ward = truth == ScanTruth::Ward;
        let truth_maps = if ward {
            svbrdf_inspector::io::fits::read_any_fit(&dir.join("fits/ground-truth")).unwrap()
        } else {
            let p = svbrdf_inspector::model::WardParams {
                diffuse: [0.5; 3],
                specular: [0.0; 3],
                f0: 0.04,
                sigma_x: 0.3,
                sigma_y: 0.3,
            };
            let mut t = SvbrdfMaps::uniform(20, 20, 1.0, 1.0, &p);
            t.normal = svbrdf_inspector::io::normal_map::read_normal_map(
                &dir.join("truth/normal.exr"),
                20,
                20,
                &[true; 400],
            )
            .unwrap()
            .normals;
            t
        };
        let c = compare(
            &ScannerSource::new(&m),
            &ScannerSource::new(&dropped),
            &truth_maps,
            ward,
        );
        report(
            &format!("weave, {name} truth, saturation 0.6"),
            m.pan_clipped.count() + m.poly_clipped.count(),
            &c,
        );
        // What the truth itself reaches: the same material without noise or
        // clipping (97.8 / 97.6 / 98.1 % for Ward / GGX / sheen).
        let clean_dir = simulate(
            &t.path().join(format!("{name}-clean")),
            truth,
            None,
            Some(0.0),
            20,
            61,
        );
        let clean = Material::load(&clean_dir, LoadOptions::default(), &mut |_| true).unwrap();
        let ceiling = truth_reach(&m, &clean);
        println!(
            "  the truth itself reaches {:.1} % of those levels (noise clips samples whose truth lies just below)",
            100.0 * ceiling
        );
        assert!((0.95..0.995).contains(&ceiling), "{name}: {ceiling}");
        // The bounds are reached more often than when they are dropped, at
        // 95 % (strictly) where the truth is the model, within a point of what
        // the truth itself reaches, with every parameter closer to the truth.
        // A Ward lobe cannot take a GGX or sheen lobe's shape: there the levels
        // measured are held (GGX 91.3 %, 96.5 % within 2 %; sheen 76.3 %,
        // 84.0 %; the truth 97.6 and 98.1 %), not the goal (docs/fitting.md: a
        // heavier bound reaches more only by biasing the Ward truth's
        // parameters).
        assert!(c.reached[0] > c.reached[1], "{name}: {c:?}");
        if ward {
            assert!(c.reached[0] >= ceiling - 0.01, "{c:?} vs {ceiling}");
        }
        let floor = match truth {
            ScanTruth::Ward => [0.95, 0.99],
            ScanTruth::Ggx => [0.90, 0.95],
            ScanTruth::Sheen => [0.75, 0.83],
        };
        assert!(
            c.reached[0] >= floor[0] && c.reached_2pct[0] >= floor[1],
            "{name}: {c:?}"
        );
        if ward {
            let (s, l) = (c.specular_mae.unwrap(), c.log_sigma_mae.unwrap());
            assert!(s[0] < s[1] && l[0] < l[1], "{c:?}");
            assert!(c.normal_deg[0] <= c.normal_deg[1] * 1.05, "{c:?}");
        }
    }
}

#[test]
fn a_sphere_whose_highlights_clip_is_fitted_to_reach_them() {
    let t = TempDir::new("clipped-sphere");
    for name in ["ward", "ggx", "sheen"] {
        // 24 lights, the brightest diffuse value at 90 % of the sensor's
        // range: the highlight clips wherever a light sees it.
        let spec = CaptureSpec {
            size: 32,
            lights: 24,
            exposure: 0.9,
            brdf: TruthBrdf::named(name).unwrap(),
            ..CaptureSpec::default()
        };
        let dir = t.path().join(name);
        write_capture(&dir, &spec).unwrap();
        let cap = DirectionalCapture::read(&dir, &mut |_| true).unwrap();
        let mut dropped = cap.clone();
        dropped.rgb_clipped = ClippedSamples::none();
        let ward = name == "ward";
        let c = compare(
            &DirectionalSource::new(&cap),
            &DirectionalSource::new(&dropped),
            &ground_truth(&spec),
            ward,
        );
        report(&format!("sphere, {name} truth, 24 lights"), cap.clipped, &c);
        // Where only the clipped samples see the lobe, the bounds are what
        // tells the fit how bright it is (dropped, 80 % of them are predicted
        // below the level with Ward truth, 74 % with GGX); with them at least
        // 95 % reach it (strictly) whatever the truth, and with Ward truth the
        // lobe's a_s F0 and width come out closer to the truth. The normals
        // stay as they were (within 0.1 deg).
        assert!(c.reached[0] > c.reached[1] + 0.05, "{name}: {c:?}");
        assert!(c.reached[0] >= 0.95, "{name}: {c:?}");
        assert!(c.normal_deg[0] <= c.normal_deg[1] + 0.1, "{name}: {c:?}");
        if ward {
            let (s, l) = (c.specular_mae.unwrap(), c.log_sigma_mae.unwrap());
            assert!(s[0] < s[1] && l[0] < l[1], "{c:?}");
        }
    }
}

#[test]
fn the_learned_fit_takes_clipped_samples_as_lower_bounds_too() {
    use svbrdf_inspector::learned::infer::{LearnedModel, fit_learned};
    use svbrdf_inspector::learned::tokens::TokenSource;
    let t = TempDir::new("clipped-learned");
    let dir = scan(t.path(), ScanTruth::Ward, 0.6, 16, 62);
    let m = Material::load(&dir, LoadOptions::default(), &mut |_| true).unwrap();
    let mut dropped = m.clone();
    dropped.pan_clipped = ClippedSamples::none();
    dropped.poly_clipped = ClippedSamples::none();
    let model = LearnedModel::shipped(svbrdf_inspector::learned::Variant::Patch).unwrap();
    let learned = |mat: &Material| {
        fit_learned(&TokenSource::new(mat), &model, &mut |_, _| true)
            .unwrap()
            .0
    };
    let (bound, drop) = (learned(&m), learned(&dropped));
    let source = ScannerSource::new(&m);
    let reach = |f: &SvbrdfMaps| clipped_reached(&source, f, 0.02).fraction();
    let (rb, rd) = (reach(&bound), reach(&drop));
    println!(
        "learned fit, weave, ward truth, saturation 0.6: {} clipped samples reached within 2 %: {:.1} % (dropped {:.1} %)",
        m.pan_clipped.count() + m.poly_clipped.count(),
        100.0 * rb,
        100.0 * rd
    );
    assert!(rb > rd && rb >= 0.95, "{rb} vs {rd}");
}
