//! The real inspector app under egui_kittest with wgpu (lavapipe in CI): it lists
//! the materials of a set, loads the selected one in the background and shows
//! MEAS beside the fits re-rendered on the GPU, steps through observations (the
//! MEAS panel changes), moves the free light by dragging (the REF panel
//! changes), opens the pixel probe on a click, shows heat maps with the
//! material's numbers and the maps tab, and shows a failed load's error.

use crate::common;

use common::{TempDir, simulate};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use svbrdf_inspector::ui::app::InspectorApp;

fn wait_until(h: &mut Harness<'_, InspectorApp>, what: &str, done: impl Fn(&InspectorApp) -> bool) {
    let start = std::time::Instant::now();
    while !done(h.state()) {
        assert!(
            start.elapsed().as_secs() < 120,
            "timed out waiting for {what}"
        );
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    h.run_steps(2);
    // Every control on screen at this point is reachable by name (what the
    // harness checks whenever a `run` settles, which a slow loader may not
    // reach before the material is shown).
    let unnamed = h.unnamed_widgets();
    assert!(unnamed.is_empty(), "after {what}, unnamed: {unnamed:#?}");
}

/// One tolerance for every snapshot: lavapipe renders deterministically, so the
/// default per-pixel colour threshold holds; a few pixels may differ in text
/// anti-aliasing.
fn snapshot_options() -> egui_kittest::SnapshotOptions {
    egui_kittest::SnapshotOptions::new().max_failed_pixels(50)
}

fn harness(paths: Vec<std::path::PathBuf>) -> Harness<'static, InspectorApp> {
    harness_of(egui::vec2(1100.0, 700.0), move |ctx| {
        InspectorApp::new(ctx, paths)
    })
}

/// A window of `size` (wgpu on lavapipe) on the app `make` builds.
fn harness_of(
    size: egui::Vec2,
    make: impl FnOnce(&egui::Context) -> InspectorApp + 'static,
) -> Harness<'static, InspectorApp> {
    Harness::builder()
        .with_size(size)
        .wgpu()
        .build_eframe(move |cc| make(&cc.egui_ctx))
}

#[test]
fn lists_materials_loads_and_steps_observations() {
    let t = TempDir::new("ui");
    simulate(t.path(), 3, 16, 8, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the first material and its panels", |a| {
        a.loaded().is_some() && a.panel_titles().len() == 2
    });
    for id in ["mat0001", "mat0002", "mat0003"] {
        h.get_by_label_contains(id);
    }
    // Issue 28.9: a new material opens auto-exposed, and remembers it.
    let e = h.state().view().exposure;
    assert!(e != 0.0 && e.abs() < 8.0, "{e}");
    assert_eq!(h.state().view().exposures.len(), 1);
    assert_eq!(
        h.state().panel_titles(),
        vec!["MEAS".to_string(), "GT".to_string()]
    );
    h.get_by_label("MEAS");
    // The folder field shows a temporary path: mask it so the snapshot is stable.
    h.mask(egui::Rect::from_min_max(
        egui::pos2(0.0, 0.0),
        egui::pos2(1100.0, 32.0),
    ));
    h.snapshot_options("inspector_material_view", &snapshot_options());
    assert_eq!(h.state().observation_count(), 688);
    h.get_by_label("Next >").click();
    h.run_steps(2);
    assert_eq!(h.state().view().observation, 1);
    // Selecting another material loads it.
    h.get_by_label_contains("mat0003").click();
    wait_until(&mut h, "the third material", |a| {
        a.selected() == Some(2) && a.loaded().is_some() && !a.busy()
    });
    assert!(
        h.state()
            .loaded()
            .unwrap()
            .material
            .files
            .dir
            .ends_with("mat0003")
    );
}

#[test]
fn a_failed_load_shows_its_error() {
    let t = TempDir::new("ui-bad");
    let dirs = simulate(t.path(), 1, 12, 8, 0.01, false);
    let pan = dirs[0].join("mat0001_pan.exr");
    let bytes = std::fs::read(&pan).unwrap();
    std::fs::write(&pan, &bytes[..bytes.len() / 2]).unwrap();
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the load to fail", |a| a.load_error().is_some());
    h.get_by_label_contains("Could not load");
    h.get_by_label_contains("mat0001_pan.exr");
}

#[test]
fn opening_a_folder_without_materials_says_so() {
    let t = TempDir::new("ui-empty");
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the listing", |a| !a.busy());
    h.get_by_label_contains("no material folders");
}

#[test]
fn fits_the_reference_in_the_background_and_shows_it() {
    let t = TempDir::new("ui-fit");
    // 48 px: nine 16 px tiles, so the fit runs over several rounds of tiles and
    // a partial result is shown before it ends.
    simulate(t.path(), 1, 48, 8, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Fit reference").click();
    h.run_steps(2);
    assert!(h.state().fitting());
    // Finished tiles show while the fit runs.
    wait_until(&mut h, "the partial fit", |a| {
        !a.fitting() || a.panel_titles().iter().any(|t| t == "REF (fitting)")
    });
    assert!(
        h.state().fitting(),
        "the fit ended before any partial result was shown"
    );
    h.get_by_label("Cancel fit");
    wait_until(&mut h, "the reference fit and the reload", |a| {
        !a.fitting() && a.panel_titles().iter().any(|t| t == "REF") && !a.busy()
    });
    assert!(h.state().fit_jobs().reference_error().is_none());
    assert!(t.path().join("mat0001/fits/reference/fit.json").exists());
    assert_eq!(
        h.state().materials()[0].fits,
        vec!["ground-truth".to_string(), "reference".to_string()]
    );
    h.get_by_label("Refit reference");
}

#[test]
fn cancelling_a_fit_stops_it_and_writes_nothing() {
    let t = TempDir::new("ui-cancel");
    simulate(t.path(), 1, 48, 8, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Fit reference").click();
    wait_until(&mut h, "the partial fit", |a| {
        a.panel_titles().iter().any(|t| t == "REF (fitting)")
    });
    h.get_by_label("Cancel fit").click();
    wait_until(&mut h, "the fit to stop", |a| !a.fitting());
    assert!(
        h.state().fit_jobs().reference_error().is_none(),
        "{:?}",
        h.state().fit_jobs().reference_error()
    );
    assert!(
        !t.path().join("mat0001/fits/reference").exists(),
        "a cancelled fit must write nothing"
    );
    h.get_by_label("Fit reference");
}

/// Issue 28.2: Refit reference, then Cancel: the earlier fit (untouched on disk)
/// is back in the REF panel, pixel for pixel as before the refit, with a notice
/// that says so, not the partial fit under the plain title.
#[test]
fn cancelling_a_refit_restores_the_earlier_fit() {
    let t = TempDir::new("ui-cancel-refit");
    // 96 px: 36 tiles, so the refit still runs after a screenshot of its
    // partial maps.
    let dirs = simulate(t.path(), 1, 96, 8, 0.01, false);
    let reference = dirs[0].join("fits/reference");
    common::copy_tree(&dirs[0].join("fits/ground-truth"), &reference);
    // A reference fit of ours (a truth, even copied, is never replaced).
    let json = reference.join("fit.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    v["producer"]["method"] = "reference".into();
    std::fs::write(&json, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    let on_disk = common::tree_bytes(&reference);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the panels", |a| {
        a.loaded().is_some() && !a.busy() && a.panel_titles().iter().any(|t| t == "REF")
    });
    let rect = panel(&h, "REF");
    let before = crop(&h.render().unwrap(), rect);
    h.get_by_label("Refit reference").click();
    wait_until(&mut h, "the partial fit", |a| {
        a.panel_titles().iter().any(|t| t == "REF (fitting)")
    });
    // The same place on screen (the status bar's job row may move the panel).
    let partial = crop(&h.render().unwrap(), rect);
    assert!(
        mean_abs_difference(&before, &partial) > 1.0,
        "the partial fit looked like the earlier one: the test shows nothing"
    );
    h.get_by_label("Cancel fit").click();
    wait_until(&mut h, "the fit to stop", |a| !a.fitting() && !a.busy());
    assert_eq!(
        h.state().fit_jobs().reference_notice(),
        Some("Reference fit cancelled; earlier fit kept")
    );
    h.get_by_label("Reference fit cancelled; earlier fit kept");
    assert!(h.state().panel_titles().iter().any(|t| t == "REF"));
    assert_eq!(panel(&h, "REF"), rect, "the layout moved after the cancel");
    let after = crop(&h.render().unwrap(), rect);
    let d = mean_abs_difference(&before, &after);
    assert!(
        d < 0.01,
        "REF after the cancel differs from the earlier fit ({d})"
    );
    assert!(common::tree_bytes(&reference) == on_disk);
}

/// Issue 26: an observation a fit never saw (`fit --hold-out`) is marked in the
/// chooser and in the fit's panel title, which says it is a prediction.
#[test]
fn held_out_observations_are_marked_in_the_chooser_and_the_titles() {
    use egui_kittest::kittest::NodeT;
    let t = TempDir::new("ui-held-out");
    let dirs = simulate(t.path(), 1, 16, 8, 0.01, false);
    let out = dirs[0].join("fits/reference");
    let (code, text) = common::run(&[
        "fit",
        "--material",
        dirs[0].to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--hold-out",
        "every:2",
    ]);
    assert_eq!(code, 0, "{text}");
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the panels", |a| {
        a.loaded().is_some() && !a.busy() && a.panel_titles().iter().any(|t| t == "REF")
    });
    // Image 1 of every:2 is the first held out.
    assert!(h.state().held_out_by(0).is_empty());
    assert_eq!(h.state().held_out_by(1), ["REF"]);
    h.get_by_label("Next >").click();
    h.run_steps(3);
    assert_eq!(h.state().view().observation, 1);
    assert!(
        h.state()
            .panel_titles()
            .iter()
            .any(|t| t == "REF (held out: predicted)"),
        "{:?}",
        h.state().panel_titles()
    );
    let name = h.state().loaded().unwrap().observations[1].name;
    let first = h.state().loaded().unwrap().observations[0].name;
    // The chooser's list names it so (and not the first, which REF saw).
    h.get_all_by_label("Observation").last().unwrap().click();
    h.run_steps(3);
    // Each entry names its image, its light's and camera's angles, and who
    // never saw it.
    let labels = |h: &Harness<'_, InspectorApp>, part: &str| -> Vec<String> {
        h.root()
            .children_recursive()
            .filter_map(|n| n.accesskit_node().label())
            .filter(|l| l.contains(part))
            .collect()
    };
    let held = labels(&h, &format!("{name}   light θ"));
    assert!(
        held.iter().any(|l| l.ends_with("(held out: REF)")),
        "{held:?}"
    );
    let seen = labels(&h, &format!("{first}   light θ"));
    assert!(
        !seen.is_empty()
            && seen
                .iter()
                .all(|l| !l.contains("held out") && l.contains("view θ")),
        "{seen:?}"
    );
    // The filter narrows the list to one rotation.
    let all = labels(&h, "light θ").len();
    h.get_by_label("Observation filter").click();
    h.run_steps(2);
    h.get_by_label("Observation filter").type_text("rot090");
    h.run_steps(3);
    let some = labels(&h, "light θ");
    assert!(
        !some.is_empty() && some.len() < all / 2,
        "{} of {all}",
        some.len()
    );
    assert!(some.iter().all(|l| l.contains("rot090")), "{some:?}");
}

#[test]
fn lls_images_are_stepped_through_as_never_fitted() {
    use egui_kittest::kittest::NodeT;
    let t = TempDir::new("ui-lls");
    let dirs = simulate(t.path(), 1, 12, 9, 0.01, true);
    let out = dirs[0].join("fits/reference");
    let (code, text) = common::run(&[
        "fit",
        "--material",
        dirs[0].to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the panels", |a| {
        a.loaded().is_some() && !a.busy() && a.panel_titles().iter().any(|t| t == "REF")
    });
    let obs = h.state().loaded().unwrap().observations.clone();
    let lit = svbrdf_inspector::rerender::observations(&h.state().loaded().unwrap().material).len();
    assert_eq!(
        obs.len(),
        lit + 280,
        "the point-lit images, then the 280 LLS ones"
    );
    assert!(obs[lit..].iter().all(|o| o.geometry.is_bar()));
    // The point-lit images REF saw are not marked; every LLS image is, for
    // REF but not for the ground truth.
    assert!(h.state().held_out_by(0).is_empty());
    assert_eq!(h.state().held_out_by(lit + 3), ["REF"]);
    h.state_mut().show_observation(lit + 3);
    h.run_steps(3);
    assert!(
        h.state()
            .panel_titles()
            .iter()
            .any(|t| t == "REF (held out: predicted)")
            && h.state().panel_titles().iter().any(|t| t == "GT"),
        "{:?}",
        h.state().panel_titles()
    );
    h.get_all_by_label("Observation").last().unwrap().click();
    h.run_steps(3);
    let name = obs[lit + 3].name.to_string();
    let entries: Vec<String> = h
        .root()
        .children_recursive()
        .filter_map(|n| n.accesskit_node().label())
        .filter(|l| l.starts_with(&name))
        .collect();
    assert!(
        entries.iter().any(|l| l.ends_with("(LLS: no fit saw it)")),
        "{entries:?}"
    );
}

/// Clicks `button` (a learned-fit job) and waits until it is done, the material
/// reloaded and a panel titled `panel` shown; the job must not have failed.
fn run_learned_job(h: &mut Harness<'_, InspectorApp>, button: &str, panel: &str) {
    h.get_by_label(button).click();
    h.run_steps(1);
    wait_until(h, &format!("the {button} job and the reload"), |a| {
        !a.learned_fitting() && a.panel_titles().iter().any(|t| t == panel) && !a.busy()
    });
    assert!(
        h.state().fit_jobs().learned_error().is_none(),
        "{:?}",
        h.state().fit_jobs().learned_error()
    );
}

#[test]
fn fits_the_learned_model_in_the_background_and_shows_ours() {
    let t = TempDir::new("ui-learned");
    simulate(t.path(), 1, 32, 8, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    assert!(!h.state().panel_titles().iter().any(|t| t == "OURS"));
    run_learned_job(&mut h, "Fit learned", "OURS");
    assert!(t.path().join("mat0001/fits/learned/fit.json").exists());
    assert_eq!(
        h.state().materials()[0].fits,
        vec!["ground-truth".to_string(), "learned".to_string()]
    );
    h.get_by_label("Refit learned");
    // The network's own maps go beside it, as a panel of their own.
    run_learned_job(&mut h, "Fit network only", "OURS (network)");
    let json =
        std::fs::read_to_string(t.path().join("mat0001/fits/learned-network/fit.json")).unwrap();
    assert!(json.contains("\"albedos\": \"the network's\""), "{json}");
    let titles = h.state().panel_titles();
    let at = |name: &str| titles.iter().position(|t| t == name).unwrap();
    assert!(at("OURS") < at("OURS (network)"), "{titles:?}");
    h.get_by_label("Refit network only");
}

/// Issue 20: while the learned fit refines, the network's own maps are
/// already on screen as "OURS (network; refining)"; the refined fit replaces
/// them when it lands.
#[test]
fn the_network_maps_show_while_the_learned_fit_refines() {
    let t = TempDir::new("ui-learned-early");
    simulate(t.path(), 1, 64, 8, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Fit learned").click();
    h.run_steps(1);
    let start = std::time::Instant::now();
    let mut seen_while_fitting = false;
    while h.state().learned_fitting() {
        assert!(start.elapsed().as_secs() < 120, "timed out");
        h.step();
        let titles = h.state().panel_titles();
        if titles.iter().any(|t| t == "OURS (network; refining)") {
            assert!(!titles.iter().any(|t| t == "OURS"), "{titles:?}");
            seen_while_fitting |= h.state().learned_fitting();
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    wait_until(&mut h, "OURS", |a| {
        a.panel_titles().iter().any(|t| t == "OURS") && !a.busy()
    });
    assert!(seen_while_fitting, "the network's maps never showed");
    let titles = h.state().panel_titles();
    assert!(!titles.iter().any(|t| t.contains("refining")), "{titles:?}");
    assert!(h.state().fit_jobs().learned_error().is_none());
}

/// The panel's pixels in a rendered frame (1 point = 1 pixel in these tests).
fn crop(img: &image::RgbaImage, rect: egui::Rect) -> Vec<u8> {
    let mut out = Vec::new();
    // The last panel may end on the window's edge.
    let (w, h) = (img.width(), img.height());
    for y in rect.top().ceil() as u32..(rect.bottom().floor() as u32).min(h) {
        for x in rect.left().ceil() as u32..(rect.right().floor() as u32).min(w) {
            out.extend_from_slice(&img.get_pixel(x, y).0);
        }
    }
    out
}

/// A set with a reference fit, opened, its first material showing MEAS, REF
/// and GT.
fn three_panels(tag: &str) -> (TempDir, Harness<'static, InspectorApp>) {
    let t = set_with_reference(tag);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the panels", |a| {
        a.loaded().is_some() && !a.busy() && a.view().panels.len() == 3
    });
    (t, h)
}

fn panel(h: &Harness<'_, InspectorApp>, title: &str) -> egui::Rect {
    h.state()
        .view()
        .panels
        .iter()
        .find(|p| p.title.starts_with(title))
        .unwrap_or_else(|| panic!("no panel {title}: {:?}", h.state().panel_titles()))
        .rect
}

fn mean_abs_difference(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x.abs_diff(*y)))
        .sum::<f64>()
        / a.len() as f64
}

/// A set whose material has its ground truth also as `fits/reference` (REF).
fn set_with_reference(tag: &str) -> TempDir {
    let t = TempDir::new(tag);
    let dirs = simulate(t.path(), 1, 32, 8, 0.01, false);
    common::copy_tree(
        &dirs[0].join("fits/ground-truth"),
        &dirs[0].join("fits/reference"),
    );
    t
}

#[test]
fn another_observation_changes_the_meas_panel() {
    let t = set_with_reference("ui-obs");
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the panels", |a| {
        a.loaded().is_some() && !a.busy() && a.panel_titles().len() == 3
    });
    assert_eq!(h.state().panel_titles(), ["MEAS", "REF", "GT"]);
    let before = crop(&h.render().unwrap(), panel(&h, "MEAS"));
    // Another LED of the same camera.
    for _ in 0..5 {
        h.get_by_label("Next >").click();
        h.run_steps(1);
    }
    h.run_steps(2);
    assert_eq!(h.state().view().observation, 5);
    let after = crop(&h.render().unwrap(), panel(&h, "MEAS"));
    let d = mean_abs_difference(&before, &after);
    println!("MEAS panel: mean |difference| {d:.2} of 255");
    assert!(d > 1.0, "the MEAS panel did not change ({d})");
}

#[test]
fn dragging_the_free_light_changes_the_ref_panel() {
    let (_t, mut h) = three_panels("ui-light");
    h.get_by_label("Free light").click();
    h.run_steps(3);
    assert!(h.state().view().free_light.is_some());
    let rect = panel(&h, "REF");
    let before = crop(&h.render().unwrap(), rect);
    let light_before = h.state().view().free_light_or_last();
    // Drag on the REF image from its centre to the lower left.
    let from = rect.center();
    let to = rect.left_bottom() + egui::vec2(10.0, -10.0);
    h.hover_at(from);
    h.run_steps(1);
    h.drag_at(from);
    h.run_steps(1);
    for k in 1..=5 {
        h.hover_at(from + (to - from) * (k as f32 / 5.0));
        h.run_steps(1);
    }
    h.drop_at(to);
    h.run_steps(2);
    let light = h.state().view().free_light_or_last();
    assert_ne!(light, light_before);
    // Lower left of the image = light towards -x, -y.
    assert!(
        light.phi < -std::f32::consts::FRAC_PI_2,
        "phi {}",
        light.phi
    );
    let after = crop(&h.render().unwrap(), rect);
    let d = mean_abs_difference(&before, &after);
    println!("REF panel: mean |difference| {d:.2} of 255");
    assert!(d > 1.0, "the REF panel did not change ({d})");
    // MEAS shows the nearest LED of the camera.
    assert!(h.state().panel_titles()[0].starts_with("MEAS (nearest LED"));
}

/// Issue 18: "Snap to nearest LED" turns the free light into the measured
/// observation of the shown camera whose LED is nearest it, shown in every
/// panel: MEAS is the measurement itself and the fits are rendered under the
/// same LED with the measurement model (not a free-light radiance).
#[test]
fn snap_to_nearest_led_shows_one_observation_in_every_panel() {
    let (_t, mut h) = three_panels("ui-snap");
    h.get_by_label("Free light").click();
    h.run_steps(3);
    let obs = h.state().loaded().unwrap().observations.clone();
    let camera = obs[h.state().view().observation].geometry.camera_mm;
    let light = h.state().view().free_light_or_last().light_mm();
    let (want, angle) =
        svbrdf_inspector::ui::app::nearest_observation(&obs, camera, light).unwrap();
    assert!(h.state().panel_titles()[0].starts_with("MEAS (nearest LED"));
    h.get_by_label_contains("Snap to nearest LED").click();
    h.run_steps(3);
    let app = h.state();
    assert!(
        app.view().free_light.is_none(),
        "still under the free light"
    );
    assert_eq!(app.view().observation, want, "{angle:.1} degrees away");
    assert_eq!(app.panel_titles(), vec!["MEAS", "REF", "GT"]);
    // Switching the free light on again puts it back where it was.
    h.get_by_label("Free light").click();
    h.run_steps(3);
    assert_eq!(h.state().view().free_light_or_last().light_mm(), light);
}

/// Issue 18: under the free light, like for like (the default) shows every
/// panel as radiance in one quantity: MEAS as the radiance under its own LED,
/// the fits as that (grey) image sees their radiance; off, MEAS is its
/// reflectance factor and the fits RGB.
#[test]
fn like_for_like_shows_every_panel_in_one_quantity() {
    let (_t, mut h) = three_panels("ui-like");
    h.get_by_label("Free light").click();
    h.run_steps(3);
    assert!(
        h.state().view().like_for_like,
        "like for like is the default"
    );
    let obs = h.state().loaded().unwrap().observations.clone();
    let camera = obs[h.state().view().observation].geometry.camera_mm;
    let light = h.state().view().free_light_or_last().light_mm();
    let (k, _) = svbrdf_inspector::ui::app::nearest_observation(&obs, camera, light).unwrap();
    let title = h.state().panel_titles()[0].clone();
    assert!(
        title.contains("radiance under its own LED"),
        "MEAS title: {title}"
    );
    let grey = |img: &[u8]| img.chunks_exact(4).all(|p| p[0] == p[1] && p[1] == p[2]);
    let rgb = h.render().unwrap();
    for name in ["MEAS", "REF", "GT"] {
        let pixels = crop(&rgb, panel(&h, name));
        assert!(
            pixels.chunks_exact(4).any(|p| p[0] > 8),
            "{name} is dark under like for like"
        );
        // The nearest image is a grey (pan) or a single-channel one: every
        // panel shows one value per pixel.
        assert!(grey(&pixels), "{name} is not grey like {}", obs[k].name);
    }
    h.get_by_label("Like for like").click();
    h.run_steps(3);
    assert!(!h.state().view().like_for_like);
    let title = h.state().panel_titles()[0].clone();
    assert!(title.contains("reflectance factor"), "MEAS title: {title}");
    let after = crop(&h.render().unwrap(), panel(&h, "REF"));
    assert!(!grey(&after), "REF in RGB is grey");
}

#[test]
fn the_free_light_gives_the_same_pixels_in_the_window_and_in_render() {
    use svbrdf_inspector::io::maps_folder::read_fit;
    use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
    use svbrdf_inspector::rerender;
    let (t, mut h) = three_panels("ui-light-rule");
    h.get_by_label("Free light").click();
    h.run_steps(3);
    let app = h.state();
    assert_eq!(
        app.view().observation,
        0,
        "the window opens on observation 0"
    );
    let obs = app.loaded().unwrap().observations.clone();
    let window = app.free_light_geometry(&obs);
    let light = app.view().free_light_or_last().light_mm();
    let dir = t.path().join("mat0001");
    // The command line's free light, at the same position.
    let out = t.path().join("free.exr");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_svbrdf-inspector"))
        .arg("render")
        .arg("--material")
        .arg(&dir)
        .arg("--fit")
        .arg(dir.join("fits/reference"))
        .arg(format!("--light={},{},{}", light.x, light.y, light.z))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, hgt, planes) =
        svbrdf_inspector::io::exr_io::read_channels_f32(&out, &["R", "G", "B"]).unwrap();
    // The window's pixels: its free light through the CPU renderer (the GPU
    // twin is held to it in gpu_render.rs).
    let m = Material::load(&dir, LoadOptions::geometry_only(), &mut |_| true).unwrap();
    let (maps, _) = read_fit(&dir.join("fits/reference")).unwrap();
    assert_eq!((w, hgt), (maps.width, maps.height));
    assert_eq!(
        window,
        rerender::free_light(&rerender::observations(&m), 0, light)
    );
    let expected = rerender::render_free_light(&maps, &m.xyz_mm, &window);
    let mut lit = 0;
    for (i, e) in expected.iter().enumerate() {
        for c in 0..3 {
            let got = planes[c][i];
            assert!(
                (got - e[c]).abs() <= 1e-6 * e[c].abs().max(1e-3),
                "pixel {i} channel {c}: render {got}, window {}",
                e[c]
            );
        }
        lit += usize::from(e[0] > 0.0);
    }
    assert!(lit > expected.len() / 2, "{lit} lit pixels");
}

#[test]
fn clicking_a_pixel_opens_the_probe_plot() {
    use egui_kittest::kittest::NodeT;
    let (_t, mut h) = three_panels("ui-probe");
    let rect = panel(&h, "MEAS");
    // The probed pixel is ringed on every panel (yellow, which no grey
    // rendering has).
    let yellow = |h: &mut Harness<'_, InspectorApp>, title: &str| {
        let r = panel(h, title);
        let img = h.render().unwrap();
        crop(&img, r)
            .chunks_exact(4)
            .filter(|p| p[0] > 200 && p[1] > 170 && p[2] < 120)
            .count()
    };
    assert_eq!(yellow(&mut h, "MEAS"), 0);
    // The centre of a 32 px image.
    h.hover_at(rect.center());
    h.run_steps(1);
    h.event(egui::Event::PointerButton {
        pos: rect.center(),
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.event(egui::Event::PointerButton {
        pos: rect.center(),
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.run_steps(3);
    let probe = h.state().view().probe.clone().expect("the probe opened");
    assert_eq!(probe.pixel, (16, 16));
    assert_eq!(probe.names.len(), h.state().observation_count());
    // REF and GT are the same maps: the same predictions.
    assert_eq!(probe.predictions.len(), 2);
    assert_eq!(probe.predictions[0].1, probe.predictions[1].1);
    h.get_by_label_contains("Pixel probe (16, 16)");
    h.get_by_label_contains("MAD REF");
    for title in ["MEAS", "REF", "GT"] {
        let n = yellow(&mut h, title);
        assert!(n > 10, "{title}: {n} ring pixels");
    }
    // Docked below the panels, never over them.
    let close = h
        .get_by_label("Close probe")
        .accesskit_node()
        .bounding_box()
        .unwrap();
    for p in &h.state().view().panels {
        assert!(
            p.rect.bottom() <= close.y0 as f32,
            "{:?} over the probe at {}",
            p.rect,
            close.y0
        );
    }
    h.get_by_label("log y").click();
    h.run_steps(2);
    assert!(h.state().view().probe_log_y);
    h.get_by_label("Close probe").click();
    h.run_steps(2);
    assert!(h.state().view().probe.is_none());
}

#[test]
fn the_errors_tab_shows_heat_maps_and_numbers_and_the_maps_tab_every_map() {
    let (_t, mut h) = three_panels("ui-errors");
    h.get_by_label("Errors").click();
    wait_until(&mut h, "the numbers", |a| {
        a.material_numbers().is_some() && !a.busy()
    });
    assert_eq!(h.state().panel_titles(), ["|REF − MEAS|", "|GT − MEAS|"]);
    let n = h.state().material_numbers().cloned().unwrap();
    assert_eq!(n.reference, "reference");
    assert_eq!(n.rows.len(), 1, "{n:?}");
    assert!(n.rows[0].1 > 0.0 && n.rows[0].1 < 0.05, "{n:?}");
    h.get_by_label_contains("MEAS vs REF");
    // Issue 28.5: another measure, its own titles and scale.
    h.get_by_label("Error measure").click();
    h.run_steps(2);
    h.get_by_label("squared").click();
    h.run_steps(3);
    assert_eq!(h.state().panel_titles(), ["(REF − MEAS)²", "(GT − MEAS)²"]);
    assert_eq!(h.state().view().error_scale, 0.0025);
    h.get_by_label("Maps").click();
    wait_until(&mut h, "the maps", |a| {
        a.maps_shown() == svbrdf_inspector::ui::maps_view::MapKind::ALL.len() && !a.busy()
    });
    if let Some(dir) = std::env::var_os("SVBRDF_TEST_SHOTS") {
        // For a look by hand: the maps tab as rendered.
        let _ = h
            .render()
            .unwrap()
            .save(std::path::Path::new(&dir).join("maps_tab.png"));
    }
    for label in [
        "a_d",
        "sigma_x",
        "normal",
        "height",
        "|REF − GT|",
        "sd normal (deg)",
        "sd ln sigma_x",
    ] {
        h.get_by_label(label);
    }
}

#[test]
fn a_maps_folder_opens_its_material_and_a_lone_one_is_explained() {
    let t = TempDir::new("ui-maps-folder");
    let dirs = simulate(t.path(), 1, 8, 8, 0.01, false);
    let list =
        svbrdf_inspector::ui::app::list_entries(&[dirs[0].join("fits/ground-truth")]).unwrap();
    assert_eq!(list.len(), 1);
    assert_eq!(list[0].dir, dirs[0]);
    let lone = t.path().join("lone");
    common::copy_tree(&dirs[0].join("fits/ground-truth"), &lone);
    let e = svbrdf_inspector::ui::app::list_entries(&[lone]).unwrap_err();
    assert!(e.contains("a maps folder on its own"), "{e}");
}

/// A set of three materials whose reference and learned fits are the ground
/// truth, except the second material's learned lobe: twice as wide in its
/// bottom-right quadrant.
fn set_with_a_spoilt_learned_fit(tag: &str) -> TempDir {
    use svbrdf_inspector::io::maps_folder::{Producer, read_fit, write_fit};
    let t = TempDir::new(tag);
    let dirs = simulate(t.path(), 3, 16, 21, 0.01, false);
    for (k, d) in dirs.iter().enumerate() {
        let (gt, _) = read_fit(&d.join("fits/ground-truth")).unwrap();
        let mut learned = gt.clone();
        if k == 1 {
            for y in 8..16 {
                for x in 8..16 {
                    let s = &mut learned.sigma[y * 16 + x];
                    *s = [(s[0] * 2.0).min(1.0), (s[1] * 2.0).min(1.0)];
                }
            }
        }
        let p = |m: &str| Producer {
            method: m.into(),
            settings: serde_json::Value::Null,
            seconds: 0.0,
        };
        write_fit(&d.join("fits/reference"), &gt, &p("reference")).unwrap();
        write_fit(&d.join("fits/learned"), &learned, &p("learned")).unwrap();
    }
    t
}

#[test]
fn the_test_set_view_lists_sorts_opens_and_keeps_flags() {
    use svbrdf_inspector::eval::{FitRoles, evaluate_set};
    use svbrdf_inspector::triage::Flag;
    let t = set_with_a_spoilt_learned_fit("ui-set");
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the first material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Test set").click();
    wait_until(&mut h, "the set's numbers", |a| {
        a.set_complete() && !a.busy()
    });
    // Every material is listed (in the material list and in the set table).
    for id in ["mat0001", "mat0002", "mat0003"] {
        assert!(h.query_all_by_label_contains(id).count() >= 2, "{id}");
    }
    // The order is the report's.
    let report = evaluate_set(t.path(), &FitRoles::default(), &|_, _, _| true).unwrap();
    let want: Vec<String> = report.materials.iter().map(|m| m.name.clone()).collect();
    let got: Vec<String> = h
        .state()
        .set_order()
        .iter()
        .map(|&k| h.state().materials()[k].id.clone())
        .collect();
    assert_eq!(got, want);
    // The spoilt material departs most: last in Figure 2's order, suggested as
    // a likely failure, its worst region in the spoilt quadrant.
    assert_eq!(got[2], "mat0002");
    let r = h.state().set_view().results[1].as_ref().unwrap();
    let worst = &r.ranking.as_ref().unwrap().regions[0];
    assert!(worst.cell.0 >= 2 && worst.cell.1 >= 2, "{worst:?}");
    h.get_by_label_contains("  likely failure");
    // "Worst region" of the first row opens that material, zoomed in.
    h.get_by_label("RMSE").click();
    h.run_steps(2);
    assert!(h.state().set_view().figure.rmse);
    h.query_all_by_label("Worst region")
        .next()
        .unwrap()
        .click_accesskit();
    wait_until(&mut h, "the opened material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    let first = h.state().set_order()[0];
    assert_eq!(h.state().selected(), Some(first));
    assert_eq!(h.state().mode(), svbrdf_inspector::ui::app::Mode::Material);
    assert!(h.state().view().zoom_pan.zoom > 1.5);
    // A flag survives a restart.
    h.state_mut().set_flag("mat0002", Flag::Failure);
    drop(h);
    assert!(t.path().join("triage.json").is_file());
    let mut h2 = harness(vec![t.path().to_path_buf()]);
    // The folders are listed on a worker: wait for the list.
    wait_until(&mut h2, "the listing", |a| !a.materials().is_empty());
    assert_eq!(
        h2.state().set_view().triage.get("mat0002").flag,
        Flag::Failure
    );
}

/// The OURS role picks which fit the test-set view compares: the learned fit
/// or the network's own maps. Here only the network's maps of the second
/// material are spoilt, so it is last in Figure 2's order only in that role.
#[test]
fn the_ours_role_switches_the_set_view_to_the_network_fit() {
    use svbrdf_inspector::io::maps_folder::{Producer, read_fit, write_fit};
    use svbrdf_inspector::learned::NETWORK_FIT;
    let t = set_with_a_spoilt_learned_fit("ui-set-role");
    let p = Producer {
        method: "learned".into(),
        settings: serde_json::Value::Null,
        seconds: 0.0,
    };
    for (k, id) in ["mat0001", "mat0002", "mat0003"].iter().enumerate() {
        let d = t.path().join(id);
        let (spoilt, _) = read_fit(&d.join("fits/learned")).unwrap();
        let (gt, _) = read_fit(&d.join("fits/ground-truth")).unwrap();
        // learned: the truth everywhere; the network's maps: the spoilt ones.
        write_fit(&d.join("fits").join(NETWORK_FIT), &spoilt, &p).unwrap();
        std::fs::remove_dir_all(d.join("fits/learned")).unwrap();
        write_fit(&d.join("fits/learned"), &gt, &p).unwrap();
        assert_eq!(k == 1, spoilt != gt);
    }
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the first material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Test set").click();
    wait_until(&mut h, "the set's numbers", |a| {
        a.set_complete() && !a.busy()
    });
    assert_eq!(h.state().set_view().learned_role(), "learned");
    let ours_vs_ref = |h: &Harness<'_, InspectorApp>| -> Vec<f64> {
        h.state()
            .set_view()
            .results
            .iter()
            .map(|r| {
                r.as_ref()
                    .and_then(|r| r.report.mad.get("learned_reference").copied())
                    .unwrap_or(f64::NAN)
            })
            .collect()
    };
    let before = ours_vs_ref(&h);
    assert!(before.iter().all(|&v| v < 1e-3), "{before:?}");
    h.state_mut().set_learned_role(NETWORK_FIT);
    h.run_steps(2);
    wait_until(&mut h, "the set's numbers in the new role", |a| {
        a.set_complete() && !a.busy()
    });
    let after = ours_vs_ref(&h);
    println!("OURS vs REF MAD: learned {before:?}, network {after:?}");
    assert!(after[1] > 10.0 * after[0].max(1e-6), "{after:?}");
    let last = *h.state().set_order().last().unwrap();
    assert_eq!(h.state().materials()[last].id, "mat0002");
}

/// Issue 19: fits another process writes (here `batch fit`, the real binary)
/// show in the open window as they land, without reopening: the list names
/// them and the shown material gains its REF panel.
#[test]
fn fits_a_batch_job_writes_show_as_they_land() {
    let t = TempDir::new("ui-watch");
    simulate(t.path(), 2, 16, 12, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the first material and its panels", |a| {
        a.loaded().is_some() && a.panel_titles().len() == 2
    });
    assert_eq!(h.state().panel_titles(), vec!["MEAS", "GT"]);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_svbrdf-inspector"))
        .args(["batch", "fit", "--set", t.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The shown material's panel and the list's entries update as the
    // watcher sees each fit land, not in one frame: wait for both.
    wait_until(
        &mut h,
        "the batch job's REF panel and both list entries",
        |a| {
            a.loaded().is_some()
                && a.panel_titles().iter().any(|p| p == "REF")
                && a.materials()
                    .iter()
                    .all(|m| m.fits.iter().any(|f| f == "reference"))
        },
    );
}

/// Issue 18: "Export figures" writes Figures 2 and 3 of the set view as SVG
/// (valid XML naming every material) and PNG into the set folder.
#[test]
fn the_set_view_exports_both_figures_as_svg_and_png() {
    let t = TempDir::new("ui-export");
    simulate(t.path(), 3, 16, 21, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the first material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Test set").click();
    wait_until(&mut h, "the set's numbers", |a| {
        a.set_complete() && !a.busy()
    });
    h.get_by_label("Export figures").click();
    wait_until(&mut h, "the export", |a| {
        a.set_view()
            .message
            .as_deref()
            .is_some_and(|m| m.starts_with("Wrote"))
    });
    for f in ["figure2.png", "figure3.png"] {
        image::open(t.path().join(f)).unwrap();
    }
    for f in ["figure2.svg", "figure3.svg"] {
        let text = std::fs::read_to_string(t.path().join(f)).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        for id in ["mat0001", "mat0002", "mat0003"] {
            assert!(
                doc.descendants()
                    .filter(|n| n.has_tag_name("text"))
                    .any(|n| n.text().is_some_and(|s| s.contains(id))),
                "{f} does not name {id}"
            );
        }
    }
    // A second export replaces our own files.
    h.get_by_label("Export figures").click();
    h.run_steps(2);
    wait_until(&mut h, "the second export", |a| {
        a.set_view()
            .message
            .as_deref()
            .is_some_and(|m| m.starts_with("Wrote"))
    });
}

/// Issue 18: at 1280 x 800 the test-set view shows every column of its table
/// (flag, note and the buttons included) inside the window: no widget lies
/// outside it.
#[test]
fn the_test_set_view_fits_a_1280_by_800_window() {
    use egui_kittest::kittest::NodeT;
    let t = set_with_a_spoilt_learned_fit("ui-fit");
    let paths = vec![t.path().to_path_buf()];
    let mut h = harness_of(egui::vec2(1280.0, 800.0), move |ctx| {
        InspectorApp::new(ctx, paths)
    });
    wait_until(&mut h, "the first material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Test set").click();
    wait_until(&mut h, "the set's numbers", |a| {
        a.set_complete() && !a.busy()
    });
    let window = egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(1280.0, 800.0));
    let outside: Vec<String> = h
        .root()
        .children_recursive()
        .filter_map(|n| {
            let b = n.accesskit_node().bounding_box()?;
            let r = egui::Rect::from_min_max(
                egui::pos2(b.x0 as f32, b.y0 as f32),
                egui::pos2(b.x1 as f32, b.y1 as f32),
            );
            (r.is_positive() && !window.expand(1.0).contains_rect(r)).then(|| {
                format!(
                    "{:?} {:?} at {r:?}",
                    n.accesskit_node().role(),
                    n.accesskit_node().label()
                )
            })
        })
        .collect();
    assert!(outside.is_empty(), "outside the window: {outside:#?}");
    for label in ["flag", "note", "Worst region"] {
        assert!(h.query_all_by_label(label).next().is_some(), "{label}");
    }
}

/// Issue 18: `?` shows every key and mouse gesture; `?` again hides them.
#[test]
fn question_mark_lists_every_shortcut() {
    let t = TempDir::new("ui-keys");
    simulate(t.path(), 1, 16, 3, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    assert!(h.query_by_label("Shortcuts").is_none());
    h.key_press(egui::Key::Questionmark);
    h.run_steps(2);
    assert!(h.state().shortcuts_shown());
    h.get_by_label("Shortcuts");
    for (key, what) in svbrdf_inspector::ui::app::SHORTCUTS {
        assert!(h.query_all_by_label(key).next().is_some(), "{key}");
        h.get_by_label(what);
    }
    h.key_press(egui::Key::Questionmark);
    h.run_steps(2);
    assert!(!h.state().shortcuts_shown());
    assert!(h.query_by_label("Shortcuts").is_none());
    // The keys do what the list says.
    h.key_press(egui::Key::Num2);
    h.run_steps(2);
    assert_eq!(h.state().view().tab, svbrdf_inspector::ui::app::Tab::Errors);
    h.key_press(egui::Key::Num3);
    h.run_steps(2);
    assert_eq!(h.state().view().tab, svbrdf_inspector::ui::app::Tab::Maps);
    h.key_press(egui::Key::Num1);
    h.key_press(egui::Key::T);
    h.run_steps(2);
    assert_eq!(
        h.state().view().tab,
        svbrdf_inspector::ui::app::Tab::Compare
    );
    assert_eq!(
        h.state().view().tone,
        svbrdf_inspector::gpu::Tone::FalseColour
    );
    h.key_press(egui::Key::T);
    h.run_steps(2);
    assert_eq!(h.state().view().tone, svbrdf_inspector::gpu::Tone::Srgb);
}

/// Down and Up step through the materials of the list.
#[test]
fn arrow_keys_step_through_the_materials() {
    let t = TempDir::new("ui-keys-materials");
    simulate(t.path(), 2, 12, 4, 0.01, false);
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    assert_eq!(h.state().selected(), Some(0));
    h.key_press(egui::Key::ArrowDown);
    h.run_steps(2);
    assert_eq!(h.state().selected(), Some(1));
    h.key_press(egui::Key::ArrowDown);
    h.run_steps(2);
    assert_eq!(h.state().selected(), Some(1), "stays at the last");
    h.key_press(egui::Key::ArrowUp);
    h.run_steps(2);
    assert_eq!(h.state().selected(), Some(0));
}

/// Issue 18: on a first start the demo's first material opens as soon as it
/// is written, while the rest of the set (and its learned fits) are still
/// being made; the others join the list as they land.
#[test]
fn the_first_demo_material_opens_before_the_set_is_complete() {
    let t = TempDir::new("ui-demo");
    let dir = t.path().join("demo");
    let spec = svbrdf_inspector::sim::SetSpec {
        materials: 5,
        size: 48,
        ..svbrdf_inspector::sim::SetSpec::default()
    };
    let d = dir.clone();
    let mut h = harness_of(egui::vec2(1100.0, 700.0), move |ctx| {
        InspectorApp::with_demo_at(ctx, d, spec)
    });
    let start = std::time::Instant::now();
    wait_until(&mut h, "the first demo material's panels", |a| {
        a.loaded().is_some() && a.panel_titles().first().is_some_and(|t| t == "MEAS")
    });
    println!(
        "first demo material on screen after {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert!(
        !svbrdf_inspector::demo::demo_ready(&dir),
        "the set was complete before its first material was shown"
    );
    wait_until(&mut h, "the whole demo set", |a| {
        a.materials().len() == 5 && svbrdf_inspector::demo::demo_ready(&dir)
    });
    assert_eq!(
        h.state().selected(),
        Some(0),
        "the shown material stayed selected"
    );
}

#[test]
fn the_ui_thread_makes_no_file_system_call_in_a_frame() {
    // Issue 32: open a set, load a material, step through it, the Errors and
    // Maps tabs, the test-set view, a reference refit and its landing: every
    // file the window reads or writes is read or written by a worker.
    use svbrdf_inspector::io::ui_thread::calls_in_frames;
    let t = TempDir::new("ui-no-disk");
    let dirs = simulate(t.path(), 2, 16, 8, 0.01, false);
    for d in &dirs {
        common::copy_tree(&d.join("fits/ground-truth"), &d.join("fits/reference"));
        let json = d.join("fits/reference/fit.json");
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        v["producer"]["method"] = "reference".into();
        std::fs::write(&json, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    }
    let before = calls_in_frames().0;
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the panels", |a| a.loaded().is_some() && !a.busy());
    for _ in 0..3 {
        h.get_by_label("Next >").click();
        h.run_steps(1);
    }
    h.get_by_label("Errors").click();
    wait_until(&mut h, "the numbers", |a| {
        a.material_numbers().is_some() && !a.busy()
    });
    h.get_by_label("Maps").click();
    wait_until(&mut h, "the maps", |a| a.maps_shown() > 0 && !a.busy());
    h.get_by_label("Compare").click();
    h.get_by_label("Refit reference").click();
    h.run_steps(2);
    wait_until(&mut h, "the refit", |a| !a.fitting() && !a.busy());
    h.get_by_label("Test set").click();
    wait_until(&mut h, "the set's numbers", |a| {
        a.set_complete() && !a.busy()
    });
    h.get_by_label("Export CSV").click();
    h.run_steps(2);
    wait_until(&mut h, "the CSV", |a| !a.busy());
    assert!(t.path().join("triage.csv").is_file());
    let (after, first) = calls_in_frames();
    assert_eq!(
        after - before,
        0,
        "file-system calls on the UI thread inside frames; the first: {first:?}"
    );
}

#[test]
fn four_panels_take_a_2_by_2_grid_where_that_makes_them_larger() {
    // Issue 28.8: MEAS, REF, OURS and GT in a tall window.
    let t = set_with_reference("ui-grid");
    let dir = t.path().join("mat0001");
    common::copy_tree(&dir.join("fits/ground-truth"), &dir.join("fits/learned"));
    let path = t.path().to_path_buf();
    let mut h = harness_of(egui::vec2(900.0, 1000.0), move |ctx| {
        InspectorApp::new(ctx, vec![path])
    });
    wait_until(&mut h, "four panels", |a| {
        a.loaded().is_some() && !a.busy() && a.panel_titles().len() == 4
    });
    let rects: Vec<egui::Rect> = h.state().view().panels.iter().map(|p| p.rect).collect();
    let tops: std::collections::BTreeSet<i64> = rects.iter().map(|r| r.top() as i64).collect();
    assert_eq!(tops.len(), 2, "two rows: {rects:?}");
    // Each panel is wider than a quarter of the window (one row's width).
    assert!(rects.iter().all(|r| r.width() > 900.0 / 4.0), "{rects:?}");
    // None overlaps another.
    for (i, a) in rects.iter().enumerate() {
        for b in &rects[i + 1..] {
            assert!(!a.shrink(1.0).intersects(b.shrink(1.0)), "{a:?} {b:?}");
        }
    }
}

#[test]
fn exports_go_to_the_folder_the_user_names() {
    // Issue 28.8: "Export to" a folder of the user's (default: the set folder).
    let t = TempDir::new("ui-export-to");
    simulate(t.path(), 2, 16, 22, 0.01, false);
    let out = t.path().join("chosen");
    std::fs::create_dir(&out).unwrap();
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the first material", |a| {
        a.loaded().is_some() && !a.busy()
    });
    h.get_by_label("Test set").click();
    wait_until(&mut h, "the set's numbers", |a| {
        a.set_complete() && !a.busy()
    });
    h.get_by_label("Export folder").click();
    h.run_steps(1);
    h.get_by_label("Export folder")
        .type_text(&out.display().to_string());
    h.run_steps(2);
    let wrote = |a: &InspectorApp| {
        a.set_view()
            .message
            .as_deref()
            .is_some_and(|m| m.starts_with("Wrote"))
    };
    h.get_by_label("Export CSV").click();
    wait_until(&mut h, "the CSV", |a| wrote(a) && !a.busy());
    h.get_by_label("Export figures").click();
    h.run_steps(2);
    wait_until(&mut h, "the figures", |a| wrote(a) && !a.busy());
    for f in ["triage.csv", "figure2.svg", "figure3.png"] {
        assert!(out.join(f).is_file(), "{f} not in the chosen folder");
        assert!(
            !t.path().join(f).exists(),
            "{f} written into the set folder"
        );
    }
    // A folder that does not exist: an error, nothing written.
    h.get_by_label("Export folder").click();
    h.run_steps(1);
    h.get_by_label("Export folder").type_text("/nonexistent");
    h.run_steps(2);
    h.get_by_label("Export CSV").click();
    wait_until(&mut h, "the failed export", |a| {
        a.set_view()
            .message
            .as_deref()
            .is_some_and(|m| m.contains("no such folder"))
            && !a.busy()
    });
}

/// Steps the window until a label containing `text` is on screen.
fn wait_for_label(h: &mut Harness<'_, InspectorApp>, text: &str) {
    let start = std::time::Instant::now();
    while h.query_all_by_label_contains(text).next().is_none() {
        assert!(
            start.elapsed().as_secs() < 120,
            "timed out waiting for {text:?}"
        );
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    h.run_steps(2);
}

/// Issue 29: Shift + drag on a panel draws a region that every panel
/// outlines; its panel shows each source's statistics and the pairs under
/// this observation and, from the background, over every observation; it is
/// saved by name with the set and cleared. A plain drag still pans.
#[test]
fn shift_drag_draws_a_region_on_every_panel_with_its_numbers() {
    let (t, mut h) = three_panels("ui-region");
    let rect = panel(&h, "MEAS");
    let cyan = |h: &mut Harness<'_, InspectorApp>, title: &str| {
        let r = panel(h, title);
        let img = h.render().unwrap();
        crop(&img, r)
            .chunks_exact(4)
            // Cyan, which no grey rendering has.
            .filter(|p| i32::from(p[2]) - i32::from(p[0]) > 80 && p[1] > p[0])
            .count()
    };
    assert_eq!(cyan(&mut h, "GT"), 0);
    let zoom_before = h.state().view().zoom_pan;
    // From a quarter to three quarters of the 32 px image.
    let from = rect.min + rect.size() * 0.26;
    let to = rect.min + rect.size() * 0.74;
    let shift = egui::Modifiers::SHIFT;
    h.hover_at(from);
    h.run_steps(1);
    h.event_modifiers(
        egui::Event::PointerButton {
            pos: from,
            button: egui::PointerButton::Primary,
            pressed: true,
            modifiers: shift,
        },
        shift,
    );
    h.run_steps(1);
    for k in 1..=5 {
        h.event_modifiers(
            egui::Event::PointerMoved(from + (to - from) * (k as f32 / 5.0)),
            shift,
        );
        h.run_steps(1);
    }
    h.event_modifiers(
        egui::Event::PointerButton {
            pos: to,
            button: egui::PointerButton::Primary,
            pressed: false,
            modifiers: shift,
        },
        shift,
    );
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.run_steps(3);
    // The drag drew the region instead of panning.
    assert_eq!(h.state().view().zoom_pan, zoom_before);
    h.get_by_label_contains("Region x 8 y 8, 16 x 16 px (256 pixels)");
    // Outlined on every panel, the other panels included.
    for title in ["MEAS", "REF", "GT"] {
        let n = cyan(&mut h, title);
        assert!(n > 20, "{title}: {n} outline pixels");
    }
    // This observation's statistics, then every observation's pairs.
    wait_for_label(&mut h, "|MEAS - REF|");
    h.get_by_label_contains("MEAS: 256 valid, 0 masked, 0 clipped");
    wait_for_label(&mut h, " observations");
    assert!(
        h.query_by_label_contains("every observation: computing")
            .is_none()
    );
    // Under this observation and over every observation.
    assert_eq!(h.query_all_by_label("MEAS vs REF").count(), 2);
    // And the region's FLIP of the images as shown.
    h.get_by_label("FLIP MEAS vs REF");
    h.get_by_label("FLIP MEAS vs GT");
    // The specular peak marked on the panels (green, which no grey rendering has).
    let green_on = |h: &mut Harness<'_, InspectorApp>, title: &str| {
        let r = panel(h, title);
        let img = h.render().unwrap();
        crop(&img, r)
            .chunks_exact(4)
            .filter(|p| i32::from(p[1]) - i32::from(p[0]) > 80 && p[1] > p[2])
            .count()
    };
    assert_eq!(green_on(&mut h, "REF"), 0);
    h.get_by_label("mark specular peak").click();
    h.run_steps(3);
    let marked = green_on(&mut h, "REF");
    println!("specular-peak overlay: {marked} green pixels on REF");
    assert!(marked > 50, "{marked}");
    // Switched off on REF alone.
    h.get_by_label("on REF").click();
    h.run_steps(3);
    assert_eq!(green_on(&mut h, "REF"), 0);
    assert_eq!(green_on(&mut h, "GT"), marked);
    h.get_by_label("on REF").click();
    h.get_by_label("mark specular peak").click();
    h.run_steps(3);
    assert_eq!(green_on(&mut h, "REF"), 0);
    // Saved by name with the set.
    h.get_by_label("Region name").click();
    h.run_steps(1);
    h.get_by_label("Region name").type_text("centre");
    h.run_steps(2);
    h.get_by_label("Save region").click();
    h.run_steps(2);
    wait_for_label(&mut h, "saved as \"centre\"");
    let saved = svbrdf_inspector::metrics::regions_file::Regions::load(t.path()).unwrap();
    let (regions, problems) = saved.of("mat0001");
    assert!(problems.is_empty());
    assert_eq!(regions.len(), 1);
    assert_eq!(regions[0].name, "centre");
    assert_eq!(
        regions[0].rect,
        svbrdf_inspector::metrics::region::Rect {
            x: 8,
            y: 8,
            w: 16,
            h: 16
        }
    );
    // Exported as CSV beside it.
    h.get_by_label("Export regions CSV").click();
    wait_for_label(&mut h, "regions.csv");
    let csv = std::fs::read_to_string(t.path().join("regions.csv")).unwrap();
    assert!(csv.contains("mat0001,\"centre\",8,8,16,16,32,32"), "{csv}");
    h.get_by_label("Clear region").click();
    h.run_steps(3);
    assert!(h.query_by_label_contains("Region x").is_none());
    assert_eq!(cyan(&mut h, "REF"), 0);
    // Drawn again from the saved list (read back on a worker after the save).
    wait_for_label(&mut h, "Saved regions");
    h.get_by_label("Saved regions").click();
    h.run_steps(2);
    h.get_by_label_contains("centre  (8, 8, 16 x 16 px)")
        .click();
    h.run_steps(3);
    h.get_by_label_contains("Region x 8 y 8, 16 x 16 px");
    assert!(cyan(&mut h, "REF") > 20);
}

/// Issue 29: the errors tab's perceptual maps, FLIP and Delta E 2000 of MEAS
/// against each fit under the shown observation (computed in the
/// background), with the means the library computes.
#[test]
fn the_errors_tab_shows_flip_and_delta_e_maps() {
    use svbrdf_inspector::metrics::perceptual::{Perceptual, Source, mean_finite, observation_map};
    let (t, mut h) = three_panels("ui-flip");
    h.get_by_label("Errors").click();
    wait_until(&mut h, "the numbers", |a| {
        a.material_numbers().is_some() && !a.busy()
    });
    let m = svbrdf_inspector::io::ubofab::Material::load(
        &t.path().join("mat0001"),
        svbrdf_inspector::io::ubofab::LoadOptions::default(),
        &mut |_| true,
    )
    .unwrap();
    let (gt, _) =
        svbrdf_inspector::io::maps_folder::read_fit(&t.path().join("mat0001/fits/ground-truth"))
            .unwrap();
    let exposure = h.state().view().exposure;
    for (choice, kind, title) in [
        ("FLIP", Perceptual::Flip, "FLIP(MEAS, REF)"),
        ("ΔE 2000", Perceptual::DeltaE2000, "ΔE(MEAS, REF)"),
    ] {
        h.get_by_label("Perceptual error").click();
        h.run_steps(2);
        h.get_by_label(choice).click();
        h.run_steps(2);
        wait_for_label(&mut h, title);
        wait_for_label(&mut h, "mean ");
        let want = mean_finite(
            &observation_map(&m, 0, (Source::Measured, Source::Fit(&gt)), kind, exposure).unwrap(),
        )
        .unwrap();
        // REF and GT are the same maps: two panels with the library's mean.
        let shown = format!("mean {want:.4}");
        assert_eq!(
            h.query_all_by_label(&shown).count(),
            2,
            "{choice}: {shown} twice"
        );
        assert!(want > 0.0, "{choice}: noise shows");
    }
    // Back to the heat maps.
    h.get_by_label("Perceptual error").click();
    h.run_steps(2);
    h.get_by_label("off").click();
    h.run_steps(3);
    assert_eq!(h.state().panel_titles(), ["|REF − MEAS|", "|GT − MEAS|"]);
}

/// Issue 29: what a region drag costs a frame. Times every frame (the
/// harness's `step`: our UI code and egui's layout; the GPU draws the panels
/// apart, in `render`) while the
/// pointer moves over a panel without and then with Shift, and prints both
/// (no timed assert: this machine is noisy). The statistics arrive from the
/// background. `SVBRDF_REGION_FRAME_SIZE=1024` measures a 1024 px material.
#[test]
fn region_drag_frames_are_timed() {
    let size: usize = std::env::var("SVBRDF_REGION_FRAME_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(48);
    let t = TempDir::new("ui-region-frames");
    let dirs = simulate(t.path(), 1, size, 8, 0.01, false);
    common::copy_tree(
        &dirs[0].join("fits/ground-truth"),
        &dirs[0].join("fits/reference"),
    );
    let mut h = harness(vec![t.path().to_path_buf()]);
    wait_until(&mut h, "the panels", |a| {
        a.loaded().is_some() && !a.busy() && a.view().panels.len() == 3
    });
    let rect = panel(&h, "MEAS");
    let timed = |h: &mut Harness<'_, InspectorApp>, shift: bool| {
        let m = if shift {
            egui::Modifiers::SHIFT
        } else {
            egui::Modifiers::NONE
        };
        let (from, to) = (rect.min + rect.size() * 0.2, rect.min + rect.size() * 0.7);
        h.hover_at(from);
        h.run_steps(1);
        h.event_modifiers(
            egui::Event::PointerButton {
                pos: from,
                button: egui::PointerButton::Secondary,
                pressed: false,
                modifiers: m,
            },
            m,
        );
        if shift {
            h.event_modifiers(
                egui::Event::PointerButton {
                    pos: from,
                    button: egui::PointerButton::Primary,
                    pressed: true,
                    modifiers: m,
                },
                m,
            );
        }
        let mut frames = Vec::new();
        for k in 1..=20 {
            h.event_modifiers(
                egui::Event::PointerMoved(from + (to - from) * (k as f32 / 20.0)),
                m,
            );
            let t0 = std::time::Instant::now();
            h.step();
            frames.push(t0.elapsed().as_secs_f64() * 1000.0);
        }
        if shift {
            h.event_modifiers(
                egui::Event::PointerButton {
                    pos: to,
                    button: egui::PointerButton::Primary,
                    pressed: false,
                    modifiers: m,
                },
                m,
            );
        }
        h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
        h.step();
        frames.sort_by(f64::total_cmp);
        (frames[frames.len() / 2], frames[frames.len() - 1])
    };
    let (hover_median, hover_max) = timed(&mut h, false);
    let (drag_median, drag_max) = timed(&mut h, true);
    println!(
        "{size} px material, frame (UI code) median / slowest: hovering {hover_median:.1} / {hover_max:.1} ms, Shift-dragging a region {drag_median:.1} / {drag_max:.1} ms"
    );
    let t0 = std::time::Instant::now();
    wait_for_label(&mut h, " observations");
    println!(
        "the region's statistics over every observation arrived {:.2} s after the drag",
        t0.elapsed().as_secs_f64()
    );
    h.get_by_label_contains("Region x");
}

/// Issue 30: "Export for renderers" in the maps tab writes the export on a
/// worker beside the material by default, shows its conversion error, and
/// shows a refusal (into the material's measurement folder) as an error.
#[test]
fn the_maps_tab_exports_for_renderers() {
    let (t, mut h) = three_panels("ui-export");
    h.get_by_label("Maps").click();
    h.run_steps(3);
    wait_for_label(&mut h, "Export for renderers:");
    h.get_by_label("Export").click();
    h.run_steps(1);
    wait_until(&mut h, "the export", |a| {
        a.renderer_export_outcome().is_some() && !a.busy()
    });
    let outcome = h.state().renderer_export_outcome().unwrap();
    let text = outcome.expect("the export succeeds");
    assert!(
        text.contains("MAD glTF vs Ward") && text.contains("x the fit's own error"),
        "{text}"
    );
    let folder = t.path().join("mat0001-reference-gltf");
    assert!(folder.join("material.gltf").is_file(), "{text}");
    assert!(folder.join("export.json").is_file());
    wait_for_label(&mut h, "Exported to");
    // Into the material folder: refused, said, nothing written there.
    let into = t.path().join("mat0001/out");
    h.get_by_label("Renderer export folder").click();
    h.run_steps(1);
    h.get_by_label("Renderer export folder")
        .type_text(&into.display().to_string());
    h.run_steps(2);
    h.get_by_label("Export").click();
    h.run_steps(1);
    wait_until(&mut h, "the refusal", |a| {
        a.renderer_export_outcome().is_some_and(|o| o.is_err()) && !a.busy()
    });
    let e = h.state().renderer_export_outcome().unwrap().unwrap_err();
    assert!(e.contains("measurement files"), "{e}");
    assert!(!into.exists());
    wait_for_label(&mut h, "Export failed:");
}

/// Issue 28: a colour image is one entry of the chooser (its three channels
/// are not listed apart), shown as colour on MEAS and the fits; the channel
/// selector shows one channel alone, in grey; Next steps over whole entries.
#[test]
fn a_colour_image_is_one_rgb_entry_shown_in_colour() {
    let (_t, mut h) = three_panels("ui-rgb");
    let colourfulness = |px: &[u8]| -> f64 {
        px.chunks_exact(4)
            .map(|p| f64::from(p[0].abs_diff(p[2])))
            .sum::<f64>()
            / (px.len() / 4) as f64
    };
    h.get_all_by_label("Observation").last().unwrap().click();
    h.run_steps(3);
    h.get_by_label("Observation filter").click();
    h.run_steps(2);
    h.get_by_label("Observation filter").type_text("poly");
    h.run_steps(2);
    assert!(
        h.query_all_by_label_contains("_R ").next().is_none(),
        "no channel is listed apart"
    );
    let entries = h.query_all_by_label_contains("(RGB)").count();
    assert!(entries > 0, "colour images are listed");
    h.query_all_by_label_contains("(RGB)")
        .next()
        .unwrap()
        .click();
    h.run_steps(4);
    let (k, rgb) = (h.state().view().observation, h.state().view().rgb);
    assert!(rgb);
    let obs = h.state().loaded().unwrap().observations.clone();
    assert_eq!(
        obs[k].geometry.colour,
        Some(0),
        "the entry is its red channel"
    );
    let img = h.render().unwrap();
    let meas = colourfulness(&crop(&img, panel(&h, "MEAS")));
    let fit = colourfulness(&crop(&img, panel(&h, "REF")));
    assert!(
        meas > 2.0 && fit > 2.0,
        "in colour: MEAS {meas:.2}, REF {fit:.2}"
    );
    // One channel alone: grey.
    h.get_by_label("Channel").click();
    h.run_steps(2);
    h.get_by_label("G").click();
    h.run_steps(4);
    assert!(!h.state().view().rgb);
    assert_eq!(obs[h.state().view().observation].geometry.colour, Some(1));
    let img = h.render().unwrap();
    let grey = colourfulness(&crop(&img, panel(&h, "MEAS")));
    assert!(grey < 0.5, "one channel is grey: {grey:.2}");
    // Next: the next entry, not the next channel.
    let before = h.state().view().observation;
    h.get_by_label("Next >").click();
    h.run_steps(3);
    let after = h.state().view().observation;
    assert_ne!(
        obs[after].name.without_colour(),
        obs[before].name.without_colour()
    );
    assert!(h.state().view().rgb, "a colour image opens in colour");
}
