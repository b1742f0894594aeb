//! The failure ranking finds a material made wrong on purpose, and where: a set
//! whose learned fits equal the ground truth except one material, whose learned
//! lobe is twice as wide in one quadrant.

use crate::common;

use common::{TempDir, simulate};
use svbrdf_inspector::io::maps_folder::read_fit;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::ranking::rank_material;

#[test]
fn the_spoilt_material_and_its_quadrant_come_first() {
    let t = TempDir::new("ranking");
    let dirs = simulate(t.path(), 3, 32, 17, 0.01, false);
    let mut scores = Vec::new();
    for (k, dir) in dirs.iter().enumerate() {
        let m = Material::load(dir, LoadOptions::default(), &mut |_| true).unwrap();
        let (gt, _) = read_fit(&dir.join("fits/ground-truth")).unwrap();
        let mut learned = gt.clone();
        if k == 1 {
            // Bottom-right quadrant: sigma doubled.
            for y in 16..32 {
                for x in 16..32 {
                    let s = &mut learned.sigma[y * 32 + x];
                    s[0] = (s[0] * 2.0).min(1.0);
                    s[1] = (s[1] * 2.0).min(1.0);
                }
            }
        }
        let r = rank_material(&m, &gt, &learned, 4, 4);
        println!(
            "{}: score {:.4}, worst cell {:?} (departure {:.4}, miss {:.4}, ln sigma {:.3})",
            dir.display(),
            r.score(),
            r.regions[0].cell,
            r.regions[0].departure,
            r.regions[0].miss,
            r.regions[0].log_sigma
        );
        assert_eq!(r.regions.len(), 16);
        assert_eq!(r.heat.len(), 32 * 32);
        if k == 1 {
            // The four cells of the spoilt quadrant lead, each with ln 2 per axis.
            for reg in &r.regions[..4] {
                assert!(reg.cell.0 >= 2 && reg.cell.1 >= 2, "{:?}", r.regions);
                assert!((reg.log_sigma - 2.0 * 2f64.ln()).abs() < 0.2, "{reg:?}");
            }
            assert!(r.regions[4].log_sigma < 1e-9);
        } else {
            assert!(r.regions.iter().all(|reg| reg.departure == 0.0));
        }
        scores.push(r.score());
    }
    let worst = (0..3)
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap();
    assert_eq!(worst, 1, "{scores:?}");
}

#[test]
fn eval_writes_figures_2_and_3_as_png_and_svg() {
    use svbrdf_inspector::eval::{FitRoles, evaluate_set};
    let t = TempDir::new("figures");
    simulate(t.path(), 3, 16, 5, 0.01, false);
    let roles = FitRoles {
        reference: "ground-truth".into(),
        learned: "ground-truth".into(),
    };
    let report = evaluate_set(t.path(), &roles, &|_, _, _| true).unwrap();
    let out = t.path().join("report.json");
    let files = svbrdf_inspector::figures::write_figures(
        &report,
        &out,
        &svbrdf_inspector::figures::FigureOptions {
            observation: 10,
            held_out: false,
        },
    )
    .unwrap();
    let name = |p: &std::path::PathBuf| p.file_name().unwrap().to_string_lossy().into_owned();
    let names: Vec<String> = files.iter().map(name).collect();
    assert_eq!(
        names,
        [
            "report.figure2.png",
            "report.figure2.svg",
            "report.figure3.png",
            "report.figure3.svg"
        ]
    );
    // The SVGs are XML whose text stays text: every material's name is there.
    for svg in [&files[1], &files[3]] {
        let text = std::fs::read_to_string(svg).unwrap();
        let doc = roxmltree::Document::parse(&text)
            .unwrap_or_else(|e| panic!("{}: not valid XML: {e}", svg.display()));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        let texts: Vec<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| n.text())
            .collect();
        for m in &report.materials {
            assert!(
                texts.iter().any(|t| t.contains(&m.name)),
                "{}: no text names {}",
                svg.display(),
                m.name
            );
        }
    }
    let f2_text = std::fs::read_to_string(&files[1]).unwrap();
    let doc = roxmltree::Document::parse(&f2_text).unwrap();
    // Issue 28.8: text is placed by its measured width (`textLength`, the
    // laid-out glyphs' advances), so no two labels on one line overlap (the
    // legend's entries included).
    let mut lines: Vec<(f64, f64, f64, String)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text") && n.attribute("transform").is_none())
        .map(|n| {
            let num = |a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
            (
                num("y"),
                num("x"),
                num("textLength"),
                n.text().unwrap_or("").to_string(),
            )
        })
        .collect();
    lines.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    assert!(
        lines.iter().any(|l| l.3.contains("noise floor")),
        "no legend in {lines:?}"
    );
    for w in lines.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if (a.0 - b.0).abs() < 1.0 {
            assert!(
                a.1 + a.2 <= b.1 + 0.5,
                "{:?} runs into {:?} in Figure 2's SVG",
                a.3,
                b.3
            );
        }
    }
    let ticks: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text().map(str::trim))
        .filter(|t| t.parse::<f64>().is_ok())
        .collect();
    // At least 3 labelled ticks, each the number it stands for at a 1, 2 or 5
    // of its decade (no `10^-2` with a caret).
    let nice = |t: &&str| {
        let v: f64 = t.parse().unwrap();
        let m = v / 10f64.powf(v.log10().floor());
        v > 0.0 && [1.0, 2.0, 5.0].iter().any(|n| (m - n).abs() < 1e-6 * n)
    };
    assert!(
        ticks.len() >= 3 && ticks.iter().all(nice),
        "Figure 2's log axis has at least 3 ticks labelled as numbers: {ticks:?}"
    );
    assert!(!f2_text.contains("10^"), "a caret in Figure 2");
    let (f2, f3) = (files[0].clone(), files[2].clone());
    for (p, min_w) in [(&f2, 700), (&f3, 1000)] {
        let img = image::open(p).unwrap().to_rgb8();
        assert!(img.width() >= min_w, "{}", p.display());
        // Something was drawn: many distinct colours (text, lines, crops), not
        // a blank panel.
        let mut colours: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        colours.sort_unstable();
        colours.dedup();
        assert!(
            colours.len() > 50,
            "{}: {} colours",
            p.display(),
            colours.len()
        );
    }
    // The three curves' colours are in Figure 2.
    let img = image::open(&f2).unwrap().to_rgb8();
    for want in [[60u8, 160, 240], [230, 120, 40], [120, 200, 90]] {
        assert!(
            img.pixels()
                .any(|p| p.0.iter().zip(want).all(|(a, b)| a.abs_diff(b) < 8)),
            "no {want:?} in figure 2"
        );
    }
}

#[test]
fn the_evaluation_cache_misses_once_an_input_changes() {
    use svbrdf_inspector::eval::{FitRoles, evaluate_material};
    use svbrdf_inspector::eval_cache::{get, key, put};
    use svbrdf_inspector::io::maps_folder::{Producer, write_fit};
    let t = TempDir::new("eval-cache");
    let dirs = simulate(t.path(), 1, 8, 5, 0.01, false);
    let cache = t.path().join("cache");
    let roles = FitRoles {
        reference: "ground-truth".into(),
        learned: "learned".into(),
    };
    let k1 = key(&dirs[0], &roles);
    assert!(get(&cache, &k1).is_none());
    let r = evaluate_material(&dirs[0], &roles, &|_| true).unwrap();
    put(&cache, &k1, &r);
    assert_eq!(get(&cache, &k1), Some(r.clone()));
    assert_eq!(key(&dirs[0], &roles), k1, "the key is stable");
    // A learned fit appears: another key, a miss.
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let p = Producer {
        method: "learned".into(),
        settings: serde_json::Value::Null,
        seconds: 0.0,
    };
    write_fit(&dirs[0].join("fits/learned"), &gt, &p).unwrap();
    let k2 = key(&dirs[0], &roles);
    assert_ne!(k2, k1);
    assert!(get(&cache, &k2).is_none());
    // Other roles: another key.
    let other = FitRoles {
        reference: "learned".into(),
        learned: "ground-truth".into(),
    };
    assert_ne!(key(&dirs[0], &other), k2);
}

/// Issue 27: the ranking reads the error bars. The same spoilt learned fit (its
/// lobes twice as wide everywhere) is a failure against a sure reference, no
/// failure against one whose error bars cover the difference (every region
/// "within error bars"), and "REF unsure" against one that knows nothing.
#[test]
fn error_bars_decide_what_counts_as_a_failure() {
    use svbrdf_inspector::model::maps::ParamSigma;
    let t = TempDir::new("ranking-sd");
    let dirs = simulate(t.path(), 1, 16, 18, 0.01, false);
    let m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let mut learned = gt.clone();
    for s in &mut learned.sigma {
        s[0] = (s[0] * 2.0).min(1.0);
        s[1] = (s[1] * 2.0).min(1.0);
    }
    let with = |sd: ParamSigma| {
        let mut r = gt.clone();
        r.uncertainty = Some(vec![sd; r.len()]);
        r
    };
    let sure = ParamSigma {
        normal_deg: 0.01,
        ln_sigma_x: 0.001,
        ln_sigma_y: 0.001,
        ..ParamSigma::default()
    };
    let wide = ParamSigma {
        normal_deg: 1.0,
        ln_sigma_x: 0.4,
        ln_sigma_y: 0.4,
        ..ParamSigma::default()
    };
    let none = rank_material(&m, &gt, &learned, 4, 8);
    let a = rank_material(&m, &with(sure), &learned, 4, 8);
    let b = rank_material(&m, &with(wide), &learned, 4, 8);
    let c = rank_material(&m, &with(ParamSigma::CAP), &learned, 4, 8);
    println!(
        "scores: no sd {:.4}, sure {:.4}, wide {:.4}, unknown {:.4}",
        none.score(),
        a.score(),
        b.score(),
        c.score()
    );
    assert!(none.score() > 0.0 && none.regions.iter().all(|r| r.within_error.is_none()));
    assert_eq!(a.score(), none.score(), "a sure reference changes nothing");
    assert!(a.regions.iter().all(|r| r.within_error == Some(0.0)));
    // ln 2 = 0.69 < 2 x 0.4: within the error bars everywhere.
    assert_eq!(b.score(), 0.0);
    assert!(
        b.regions
            .iter()
            .all(|r| r.explained_by_error() && !r.ref_unsure())
    );
    assert_eq!(c.score(), 0.0);
    assert_eq!(c.ref_unsure_regions(), c.regions.len());
}

/// Where the truth is known the ranking is relative to the noise floor: a
/// material whose fits differ from the measurements by what the sensor noise
/// and shadows leave (brushed metal, normalised by a small diffuse albedo) is
/// no likely failure, while one whose OURS is really wrong still is.
#[test]
fn the_ranking_is_relative_to_the_noise_floor_where_the_truth_is_known() {
    use svbrdf_inspector::fit::observations::ScannerSource;
    use svbrdf_inspector::fit::reference::{ReferenceSettings, fit_source};
    use svbrdf_inspector::ranking::rank_material_over;
    let t = TempDir::new("ranking-floor");
    // Material 6 of a set is brushed metal (sim::family_of(5)).
    let dirs = simulate(t.path(), 6, 24, 18, 0.01, false);
    let model =
        svbrdf_inspector::learned::LearnedModel::shipped(svbrdf_inspector::learned::Variant::Patch)
            .unwrap();
    let threshold = 0.05;
    for (k, dir) in dirs.iter().enumerate() {
        let m = Material::load(dir, LoadOptions::default(), &mut |_| true).unwrap();
        let (gt, _) = read_fit(&dir.join("fits/ground-truth")).unwrap();
        let (reference, _) = fit_source(
            &ScannerSource::new(&m),
            None,
            &ReferenceSettings::default(),
            &|_| true,
            &|_| {},
        )
        .unwrap();
        let tokens = svbrdf_inspector::learned::tokens::TokenSource::new(&m);
        let (learned, _) =
            svbrdf_inspector::learned::infer::fit_learned(&tokens, &model, &mut |_, _| true)
                .unwrap();
        let plain = rank_material(&m, &reference, &learned, 4, 8);
        let floored = rank_material_over(&m, &reference, &learned, Some(&gt), 4, 8);
        // OURS made wrong on purpose: every lobe four times as wide.
        let mut spoilt = learned.clone();
        for s in &mut spoilt.sigma {
            *s = s.map(|x| (x * 4.0).min(1.0));
        }
        let bad = rank_material_over(&m, &reference, &spoilt, Some(&gt), 4, 8);
        let worst = |r: &svbrdf_inspector::ranking::Ranking| r.regions[0].score;
        println!(
            "{} ({}): score {:.4}, relative to the noise floor {:.4} (floor {:.4}); worst region before the error bars {:.4} -> {:.4}; OURS spoilt {:.4}",
            dir.file_name().unwrap().to_string_lossy(),
            m.info.name,
            plain.score(),
            floored.score(),
            floored.regions[0].noise_floor.unwrap_or(0.0),
            worst(&plain),
            worst(&floored),
            bad.score()
        );
        assert!(floored.score() <= plain.score() + 1e-12);
        assert!(floored.regions.iter().all(|r| r.noise_floor.is_some()));
        if m.info.name.contains("brushed") {
            // Its raw worst region is mostly the floor (0.34 in these units).
            assert!(
                floored.score() < threshold,
                "brushed metal flagged: {}",
                floored.score()
            );
            assert!(
                worst(&floored) < 0.5 * worst(&plain),
                "{} {}",
                worst(&floored),
                worst(&plain)
            );
        }
        assert!(
            bad.score() > floored.score() + 0.02,
            "{k}: a spoilt OURS must stand out: {} vs {}",
            bad.score(),
            floored.score()
        );
        // An OURS with half the diffuse albedo is no longer "within the
        // error bars" (the colour solve's say otherwise).
        let mut dim = learned.clone();
        for d in &mut dim.diffuse {
            *d = d.map(|x| 0.5 * x);
        }
        let dim = rank_material_over(&m, &reference, &dim, Some(&gt), 4, 8);
        println!("  OURS with half the diffuse albedo: {:.4}", dim.score());
        assert!(
            dim.score() > threshold,
            "{k}: a halved albedo must be flagged: {}",
            dim.score()
        );
        // Without the truth (a real scan): the floor estimated from the
        // reference fit's best pixels does the same job.
        let estimated = rank_material_over(&m, &reference, &learned, None, 4, 8);
        let bad_estimated = rank_material_over(&m, &reference, &spoilt, None, 4, 8);
        println!(
            "  without the truth: score {:.4} (estimated floor {:.4}), worst region before the error bars {:.4}, OURS spoilt {:.4}",
            estimated.score(),
            estimated.regions[0].noise_floor.unwrap_or(0.0),
            worst(&estimated),
            bad_estimated.score()
        );
        assert!(estimated.score() <= plain.score() + 1e-12);
        assert!(estimated.regions.iter().all(|r| r.noise_floor.is_some()));
        if m.info.name.contains("brushed") {
            assert!(
                estimated.score() < threshold,
                "brushed metal flagged without the truth: {}",
                estimated.score()
            );
            assert!(worst(&estimated) < 0.7 * worst(&plain));
        }
        assert!(
            bad_estimated.score() > estimated.score() + 0.02,
            "{k}: a spoilt OURS must stand out without the truth too: {} vs {}",
            bad_estimated.score(),
            estimated.score()
        );
    }
}
