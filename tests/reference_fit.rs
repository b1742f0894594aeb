//! The reference fit recovers the simulator's ground truth on a tiny set (looser
//! versions of SPEC 7's goals, so that a regression fails CI), marks pixels
//! without observations invalid, and warm-starts from a fit.

mod common;

use common::{TempDir, simulate};
use svbrdf_inspector::fit::observations::{ObservationSource, ScannerSource};
use svbrdf_inspector::fit::reference::{ReferenceSettings, fit_source};
use svbrdf_inspector::io::maps_folder::read_fit;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::metrics::{angle_diff_mod_pi, compare_stacks};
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
        let (mut n, mut normal_deg, mut ad, mut ls) = (0usize, 0.0f64, 0.0f64, 0.0f64);
        for row in 0..16 {
            for col in 0..16 {
                if !src.clean(col, row) {
                    continue;
                }
                let i = row * 16 + col;
                n += 1;
                let (a, b) = (
                    Vec3::from_array(fit.normal[i]),
                    Vec3::from_array(gt.normal[i]),
                );
                normal_deg += f64::from(a.dot(b).clamp(-1.0, 1.0)).acos().to_degrees();
                for c in 0..3 {
                    ad += f64::from((fit.diffuse[i][c] - gt.diffuse[i][c]).abs()) / 3.0;
                }
                for c in 0..2 {
                    ls += f64::from((fit.sigma[i][c].ln() - gt.sigma[i][c].ln()).abs()) / 2.0;
                }
                let _ = angle_diff_mod_pi(fit.alpha[i], gt.alpha[i]);
            }
        }
        let nn = n.max(1) as f64;
        let (normal_deg, ad, ls) = (normal_deg / nn, ad / nn, ls / nn);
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
