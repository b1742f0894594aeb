//! Issue 26.4: OURS where REF holds. On directional sphere captures with GGX
//! and sheen truth the learned fit's mean normal error per zenith band up to
//! 85 deg stays within 1.25 x the reference fit's (plus a floor of 0.3 deg,
//! where both are far below what a scientist can see); the refinement sends a
//! pixel its polish leaves unexplained to the reference fit's own search
//! (`learned::infer::refine::FALLBACK_COST`) and keeps the reference's fit
//! where it explains the pixel better by the robust cost both minimise. The
//! same holds on threads that shadow each other (`--capture ridges`), where
//! by the squared cost a polished normal 30-47 deg off won on a few flank
//! pixels (OURS 1.05 against REF 0.15 deg at 30-60 deg before).

use crate::common::TempDir;
use svbrdf_inspector::fit::observations::DirectionalSource;
use svbrdf_inspector::fit::reference::{ReferenceSettings, fit_source};
use svbrdf_inspector::io::directional::DirectionalCapture;
use svbrdf_inspector::learned::infer::{LearnedModel, fit_learned};
use svbrdf_inspector::learned::tokens::TokenSource;
use svbrdf_inspector::metrics::normal_errors;
use svbrdf_inspector::sim::capture::{CaptureShape, CaptureSpec, ground_truth, write_capture};
use svbrdf_inspector::sim::truth::TruthBrdf;

#[test]
fn the_learned_fit_keeps_up_with_the_reference_fit_down_to_the_rim() {
    let t = TempDir::new("rim");
    let model = LearnedModel::shipped(svbrdf_inspector::learned::Variant::Patch).unwrap();
    let mut table = Vec::new();
    for (name, shape, brdf) in [
        ("sphere, ggx", CaptureShape::Sphere, "ggx"),
        ("sphere, sheen", CaptureShape::Sphere, "sheen"),
        ("ridges, ward", CaptureShape::Ridges, "ward"),
        ("ridges, ggx", CaptureShape::Ridges, "ggx"),
        ("ridges, sheen", CaptureShape::Ridges, "sheen"),
    ] {
        let spec = CaptureSpec {
            shape,
            size: 40,
            brdf: TruthBrdf::named(brdf).unwrap(),
            ..CaptureSpec::default()
        };
        let dir = t.path().join(name.replace([',', ' '], ""));
        write_capture(&dir, &spec).unwrap();
        let cap = DirectionalCapture::read(&dir, &mut |_| true).unwrap();
        let truth = ground_truth(&spec);
        let t0 = std::time::Instant::now();
        let (reference, _) = fit_source(
            &DirectionalSource::new(&cap),
            None,
            &ReferenceSettings::default(),
            &|_| true,
            &|_| {},
        )
        .unwrap();
        let t1 = std::time::Instant::now();
        let (learned, stats) =
            fit_learned(&TokenSource::directional(&cap), &model, &mut |_, _| true).unwrap();
        let t2 = std::time::Instant::now();
        println!(
            "{name}: {} of {} pixels fell back to the reference fit's search; reference fit {:.2} s, learned {:.2} s",
            stats.refinement.reference_fallback,
            stats.refinement.pixels,
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64()
        );
        let e = |f: &svbrdf_inspector::model::SvbrdfMaps| {
            normal_errors(&truth.normal, &f.normal, &cap.mask, f.validity.as_deref())
        };
        let (r, l) = (e(&reference), e(&learned));
        for k in 0..4 {
            let (rb, lb) = (&r.bands[k], &l.bands[k]);
            let (Some(rm), Some(lm)) = (rb.mean_deg, lb.mean_deg) else {
                continue;
            };
            println!(
                "{name}: zenith {:.0}-{:.0} deg ({} px): REF {rm:.2}, OURS {lm:.2} deg, ratio {:.2}",
                rb.zenith_deg.0,
                rb.zenith_deg.1,
                rb.pixels,
                lm / rm.max(1e-9)
            );
            table.push((name, k, rm, lm));
        }
    }
    for (name, k, rm, lm) in table {
        assert!(
            lm <= 1.25 * rm + 0.3,
            "{name}, band {k}: OURS {lm:.2} vs REF {rm:.2} deg"
        );
    }
}
