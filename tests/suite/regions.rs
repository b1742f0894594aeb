//! The region panel's numbers (docs/metrics.md#regions): statistics per
//! source under one observation, the pairs there, and over every observation
//! the same numbers as `eval --region`.

use svbrdf_inspector::eval::{FitRoles, evaluate_material_in};
use svbrdf_inspector::io::images::observations;
use svbrdf_inspector::io::maps_folder::{Producer, read_fit, write_fit};
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::metrics::region::Rect;
use svbrdf_inspector::metrics::region_sources::{
    CLIPPED, MASKED, PEAK, region_all_observations, region_observation,
};

#[test]
fn region_numbers_match_direct_sums_and_eval_region() {
    let t = crate::common::TempDir::new("region-panel");
    let dirs = crate::common::simulate(t.path(), 1, 24, 13, 0.02, false);
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let p = Producer {
        method: "test".into(),
        settings: serde_json::Value::Null,
        seconds: 0.0,
    };
    let mut spoilt = gt.clone();
    for d in &mut spoilt.diffuse {
        *d = d.map(|c| 0.5 * c);
    }
    write_fit(&dirs[0].join("fits/reference"), &gt, &p).unwrap();
    write_fit(&dirs[0].join("fits/learned"), &spoilt, &p).unwrap();
    let m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let rect = Rect {
        x: 3,
        y: 5,
        w: 10,
        h: 7,
    };
    let n = f64::from(gt.max_diffuse());
    let obs = observations(&m);
    let image = &obs[4];
    let r = region_observation(
        &m,
        &[("REF".into(), &gt), ("OURS".into(), &spoilt)],
        image,
        rect,
        n,
    );
    let titles: Vec<&str> = r.sources.iter().map(|s| s.title.as_str()).collect();
    assert_eq!(
        titles,
        ["MEAS", "REF", "OURS", "|MEAS - REF|", "|MEAS - OURS|"]
    );
    // MEAS's statistics from its own values.
    let mut plane = vec![0.0; 24 * 24];
    image.values_into(&m, &mut plane);
    let vals: Vec<f64> = rect
        .pixels(24)
        .map(|i| f64::from(plane[i]))
        .filter(|v| *v >= 0.0)
        .collect();
    let meas = &r.sources[0].stats;
    assert_eq!(meas.valid + meas.masked + meas.clipped, 70);
    assert_eq!(meas.valid, vals.len());
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    let c = meas.channels[0].unwrap();
    assert!((c.mean - mean).abs() < 1e-9, "{} vs {mean}", c.mean);
    assert_eq!(
        r.sources[0].histogram.counts.iter().sum::<u64>() as usize,
        meas.valid
    );
    // MEAS vs REF by hand.
    let mut rendered = vec![0.0; 24 * 24];
    svbrdf_inspector::rerender::render_observation(&gt, &m.xyz_mm, &image.geometry, &mut rendered);
    let (mut abs, mut k) = (0.0, 0);
    for i in rect.pixels(24) {
        if plane[i] >= 0.0 && rendered[i] >= 0.0 {
            abs += (f64::from(plane[i]) - f64::from(rendered[i])).abs();
            k += 1;
        }
    }
    let (title, mad, _, count) = &r.pairs[0];
    assert_eq!(title, "MEAS vs REF");
    assert_eq!(*count, k);
    assert!((mad - abs / k as f64 / n).abs() < 1e-9, "{mad}");
    assert_eq!(r.pairs[2].0, "OURS vs REF");
    assert!(r.pairs[2].1 > 10.0 * r.pairs[0].1, "{:?}", r.pairs);
    // The overlays' flags: one per region pixel, the peak count theirs.
    assert_eq!(r.flags.len(), 70);
    assert_eq!(
        r.flags.iter().filter(|&&f| f & PEAK != 0).count(),
        r.specular_peak.unwrap()
    );
    assert_eq!(
        r.flags
            .iter()
            .filter(|&&f| f & (CLIPPED | MASKED) != 0)
            .count(),
        meas.masked + meas.clipped
    );

    // Over every observation: eval --region's numbers, to the last bit.
    let (rows, observations) =
        region_all_observations(&m, (Some(&gt), Some(&spoilt)), rect, n, &|_| true).unwrap();
    let report =
        evaluate_material_in(&dirs[0], &FitRoles::default(), Some("3,5,10,7"), &|_| true).unwrap();
    assert_eq!(observations, report.observations);
    for (key, mad, rmse) in rows {
        assert_eq!(mad, report.mad[key], "{key}");
        assert_eq!(rmse, report.rmse[key], "{key}");
    }
    // Cancelled: nothing.
    assert!(region_all_observations(&m, (Some(&gt), None), rect, n, &|_| false).is_none());
}
