//! The GPU panel renderer (`shaders/panel.wgsl`, lavapipe in CI) against its CPU
//! twin `rerender`: a simulated material's ground-truth fit under measured
//! observations (measurement model), under free lights (radiance), and the error
//! heat map's values, rendered into a float target one texel per pixel.
//!
//! Tolerance: the albedos and F0 go to the GPU as half floats, so the values may
//! differ by their rounding (relative 2^-11 per albedo) plus single-precision
//! differences of `exp`/`pow`: relative 2e-3 or 2e-4 absolute, with at most 0.5 %
//! of the pixels (grazing, narrow highlights) allowed up to 2 %.

use crate::common;

use common::{TempDir, simulate};
use svbrdf_inspector::gpu::{ErrorMeasure, PanelSpec, Renderer, Show, Target, Tone, headless};
use svbrdf_inspector::io::maps_folder::read_fit;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::model::measurement::measured_radiance;
use svbrdf_inspector::model::{FreeLight, Lighting, Vec3};
use svbrdf_inspector::rerender::{self, Stack};

fn spec(left: Show, lighting: Lighting) -> PanelSpec {
    PanelSpec {
        left,
        right: left,
        wipe: None,
        lighting,
        like_for_like: None,
        rgb: false,
        exposure_stops: 0.0,
        tone: Tone::Raw,
        error: ErrorMeasure::Absolute,
        error_scale: 1.0,
        view: [0.0, 0.0, 1.0, 1.0],
    }
}

fn floats(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// Draws panel `slot` of `spec` into `target` and reads it back (RGBA floats).
fn draw_panel(
    state: &egui_wgpu::RenderState,
    renderer: &mut Renderer,
    target: &Target,
    slot: usize,
    spec: &PanelSpec,
) -> Vec<f32> {
    let (device, queue) = (&state.device, &state.queue);
    renderer.prepare_panel(device, queue, slot, spec);
    let mut enc = device
        .create_command_encoder(&svbrdf_inspector::gpu::wgpu::CommandEncoderDescriptor::default());
    target.draw(&mut enc, renderer, slot, Some(0), None);
    queue.submit([enc.finish()]);
    floats(&target.read(device, queue))
}

/// Checks `gpu` (RGBA per pixel) channel `c` against `cpu`, relative to the
/// magnitudes `scale` (the rendered values); returns the worst relative
/// difference.
fn compare(what: &str, gpu: &[f32], cpu: &[f32], c: usize, scale: &[f32]) -> f32 {
    let mut worst = 0.0f32;
    let mut loose = 0;
    for (i, &want) in cpu.iter().enumerate() {
        let got = gpu[4 * i + c];
        let err = (got - want).abs();
        let s = scale[i].abs();
        worst = worst.max(err / s.max(0.1));
        if err > (2e-3 * s).max(2e-4) {
            loose += 1;
            assert!(
                err <= (2e-2 * s).max(2e-3),
                "{what}: pixel {i}: gpu {got} cpu {want}"
            );
        }
    }
    assert!(
        loose * 200 <= cpu.len(),
        "{what}: {loose} of {} pixels beyond the tight tolerance",
        cpu.len()
    );
    worst
}

#[test]
fn panels_match_the_cpu_renderer() {
    let t = TempDir::new("gpu");
    let dirs = simulate(t.path(), 2, 24, 5, 0.01, false);
    let state = match headless() {
        Ok(s) => s,
        Err(e) => panic!("the GPU renderer needs a wgpu adapter (lavapipe in CI): {e}"),
    };
    println!("adapter: {:?}", state.adapter.get_info());
    let (device, queue) = (&state.device, &state.queue);
    let format = svbrdf_inspector::gpu::wgpu::TextureFormat::Rgba32Float;
    let mut renderer = Renderer::new(device, queue, format);
    for dir in &dirs {
        let m = Material::load(dir, LoadOptions::default(), &mut |_| true).unwrap();
        let (gt, _) = read_fit(&dir.join("fits/ground-truth")).unwrap();
        let (w, h) = (m.width, m.height);
        renderer
            .set_material(device, queue, w, h, &m.xyz_mm)
            .unwrap();
        renderer.set_fits(device, queue, &[&gt]).unwrap();
        let target = Target::new(device, w as u32, h as u32, format);
        let obs = rerender::observations(&m);
        let mut worst = 0.0f32;
        // Pan and poly observations from every camera.
        for k in (0..obs.len()).step_by(37) {
            let (o, name) = (obs[k].geometry, obs[k].name);
            let mut meas = vec![0.0; w * h];
            obs[k].values_into(&m, &mut meas);
            renderer.set_measured(queue, &meas).unwrap();
            let mut cpu = vec![0.0; w * h];
            rerender::render_observation(&gt, &m.xyz_mm, &o, &mut cpu);
            for (slot, show) in [Show::Measured, Show::FitA, Show::ErrorAMeasured]
                .into_iter()
                .enumerate()
            {
                let lit = spec(show, Lighting::Observation(o));
                let gpu = draw_panel(&state, &mut renderer, &target, slot, &lit);
                let what = format!("{name} {show:?}");
                match show {
                    Show::Measured => {
                        for (i, &v) in meas.iter().enumerate() {
                            let (got, valid) = (gpu[4 * i], gpu[4 * i + 3]);
                            if v < 0.0 {
                                assert_eq!(valid, 0.0, "{what}: masked pixel {i}");
                            } else {
                                assert_eq!(got, v, "{what}: pixel {i}");
                            }
                        }
                    }
                    Show::FitA => worst = worst.max(compare(&what, &gpu, &cpu, 0, &cpu)),
                    _ => {
                        // |fit - meas| where both are valid, flagged as an error.
                        let err: Vec<f32> = cpu
                            .iter()
                            .zip(&meas)
                            .map(|(&c, &v)| if v < 0.0 { 0.0 } else { (c - v).abs() })
                            .collect();
                        for (i, &v) in meas.iter().enumerate() {
                            assert_eq!(gpu[4 * i + 3], if v < 0.0 { 0.0 } else { 2.0 }, "{what}");
                        }
                        compare(&what, &gpu, &err, 0, &cpu);
                    }
                }
            }
        }
        // Under the linear light source (the bar's 16-point sum in both).
        for (r, k) in [(0usize, 0usize), (1, 5), (2, 9), (4, 13)] {
            let rot = &m.calibration.rotations[r];
            let bar = svbrdf_inspector::model::BarLight::new(rot.lls_corners_mm[k]);
            let camera = *rot
                .cameras_mm
                .values()
                .nth(k % rot.cameras_mm.len())
                .unwrap();
            let o = svbrdf_inspector::model::Observation::under_bar(
                bar,
                camera,
                svbrdf_inspector::model::measurement::LUMINANCE_WEIGHTS,
            );
            let mut cpu = vec![0.0; w * h];
            rerender::render_observation(&gt, &m.xyz_mm, &o, &mut cpu);
            let lit = spec(Show::FitA, Lighting::Observation(o));
            let gpu = draw_panel(&state, &mut renderer, &target, 0, &lit);
            worst = worst.max(compare(
                &format!("LLS rot {r} angle {k}"),
                &gpu,
                &cpu,
                0,
                &cpu,
            ));
            // Not the point light at the bar's centre (so the check can fail).
            let mut point = vec![0.0; w * h];
            let centre = svbrdf_inspector::model::Observation { bar: None, ..o };
            rerender::render_observation(&gt, &m.xyz_mm, &centre, &mut point);
            assert!(
                point
                    .iter()
                    .zip(&cpu)
                    .any(|(a, b)| (a - b).abs() > 1e-2 * b.abs().max(0.1))
            );
        }
        // Free lights from several directions and distances; camera overhead.
        for (k, &(theta, phi, d)) in [
            (0.2f32, 0.3f32, 400.0f32),
            (0.9, 2.0, 250.0),
            (1.3, -1.0, 900.0),
        ]
        .iter()
        .enumerate()
        {
            let light = FreeLight {
                light_mm: Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                ) * d,
                camera_mm: Vec3::new(10.0, -20.0, 640.0),
                reference_distance_mm: 300.0,
            };
            let lit = spec(Show::FitA, Lighting::Free(light));
            let gpu = draw_panel(&state, &mut renderer, &target, 0, &lit);
            let cpu = rerender::render_free_light(&gt, &m.xyz_mm, &light);
            for c in 0..3 {
                let channel: Vec<f32> = cpu.iter().map(|p| p[c]).collect();
                worst = worst.max(compare(
                    &format!("free light {k} channel {c}"),
                    &gpu,
                    &channel,
                    c,
                    &channel,
                ));
            }
        }
        // Like for like under a free light: MEAS as the radiance under its own
        // LED, the fits' radiance as that image sees it (a pan image's grey
        // weights, a poly image's channel).
        let light = FreeLight {
            light_mm: Vec3::new(120.0, -60.0, 380.0),
            camera_mm: Vec3::new(10.0, -20.0, 640.0),
            reference_distance_mm: 450.0,
        };
        let rgb = rerender::render_free_light(&gt, &m.xyz_mm, &light);
        let pan = obs.iter().position(|o| o.stack == Stack::Pan);
        let poly = obs.iter().position(|o| o.stack == Stack::Poly);
        for k in [pan, poly].into_iter().flatten() {
            let (o, name) = (obs[k].geometry, obs[k].name);
            let mut meas = vec![0.0; w * h];
            obs[k].values_into(&m, &mut meas);
            renderer.set_measured(queue, &meas).unwrap();
            let want_meas: Vec<f32> = meas
                .iter()
                .zip(&m.xyz_mm)
                .map(|(&v, &p)| {
                    if v < 0.0 {
                        0.0
                    } else {
                        measured_radiance(v, p, o.led_mm, light.reference_distance_mm)
                    }
                })
                .collect();
            let want_fit: Vec<f32> = rgb.iter().map(|&c| o.as_observed(c)).collect();
            for (slot, show, want) in [(0, Show::Measured, &want_meas), (1, Show::FitA, &want_fit)]
            {
                let mut s = spec(show, Lighting::Free(light));
                s.like_for_like = Some(o);
                let gpu = draw_panel(&state, &mut renderer, &target, slot, &s);
                let what = format!("like for like, {name} {show:?}");
                worst = worst.max(compare(&what, &gpu, want, 0, want));
                // Grey: all three channels carry the one value.
                for i in 0..w * h {
                    assert_eq!(gpu[4 * i], gpu[4 * i + 2], "{what}: pixel {i}");
                }
            }
        }
        println!("{}: worst relative difference {worst:.2e}", dir.display());
    }
}

/// A renderer for the bookkeeping tests, with a matte grey Ward material and
/// its 4 x 4 maps.
fn small_renderer(
    device: &svbrdf_inspector::gpu::wgpu::Device,
    queue: &svbrdf_inspector::gpu::wgpu::Queue,
) -> (
    Renderer,
    svbrdf_inspector::model::WardParams,
    svbrdf_inspector::model::SvbrdfMaps,
) {
    let r = Renderer::new(
        device,
        queue,
        svbrdf_inspector::gpu::wgpu::TextureFormat::Rgba8Unorm,
    );
    let p = svbrdf_inspector::model::WardParams {
        diffuse: [0.5; 3],
        specular: [0.0; 3],
        f0: 0.04,
        sigma_x: 0.2,
        sigma_y: 0.2,
    };
    let maps = svbrdf_inspector::model::SvbrdfMaps::uniform(4, 4, 4.0, 4.0, &p);
    (r, p, maps)
}

#[test]
fn a_fit_of_another_size_is_refused() {
    let state = headless().expect("a wgpu adapter");
    let (device, queue) = (&state.device, &state.queue);
    let (mut r, p, maps) = small_renderer(device, queue);
    let pos = rerender::nominal_positions(&maps);
    r.set_material(device, queue, 4, 4, &pos).unwrap();
    let other = svbrdf_inspector::model::SvbrdfMaps::uniform(5, 4, 5.0, 4.0, &p);
    let e = r.set_fits(device, queue, &[&other]).unwrap_err();
    assert!(e.to_string().contains("a fit is 20 values"), "{e}");
    assert!(r.set_measured(queue, &[0.0; 3]).is_err());
    assert!(r.set_material(device, queue, 4, 4, &pos[..3]).is_err());
}

/// The renderer keeps what it uploaded: the same material, fits version and
/// observation upload nothing; another material drops its fits and measured
/// image, so they are uploaded again even under the same names.
#[test]
fn the_renderer_uploads_only_what_changed() {
    let state = headless().expect("a wgpu adapter");
    let (device, queue) = (&state.device, &state.queue);
    let (mut r, _, maps) = small_renderer(device, queue);
    let pos = rerender::nominal_positions(&maps);
    let maps = std::sync::Arc::new(maps);
    let meas = [[0.25f32; 3]; 16];
    let sync = |r: &mut Renderer, id: u64, fits: u64, obs: usize| {
        [
            r.sync_material(device, queue, id, (4, 4), &pos).unwrap(),
            r.sync_fits(device, queue, fits, std::slice::from_ref(&maps))
                .unwrap(),
            r.sync_measured(queue, (obs, false), &meas).unwrap(),
        ]
    };
    assert_eq!(sync(&mut r, 1, 0, 0), [true; 3]);
    assert_eq!(sync(&mut r, 1, 0, 0), [false; 3]);
    assert_eq!(sync(&mut r, 1, 1, 0), [false, true, false]);
    assert_eq!(sync(&mut r, 1, 1, 3), [false, false, true]);
    assert_eq!(sync(&mut r, 2, 1, 3), [true; 3]);
    // A failed upload leaves nothing recorded: the next sync tries again.
    assert!(r.sync_measured(queue, (4, false), &meas[..3]).is_err());
    assert!(r.sync_measured(queue, (4, false), &meas).unwrap());
    // The same observation as a colour image's RGB is another upload.
    assert!(r.sync_measured(queue, (4, true), &meas).unwrap());
    // A new list of fits packs only those it did not hold: the same fit
    // (the same Arc) is reused, an equal copy is packed.
    let packed = r.fits_packed();
    let copy = std::sync::Arc::new((*maps).clone());
    assert!(
        r.sync_fits(device, queue, 7, &[maps.clone(), copy.clone()])
            .unwrap()
    );
    assert_eq!(r.fits_packed(), packed + 1);
    assert!(
        r.sync_fits(device, queue, 8, &[copy, maps.clone()])
            .unwrap()
    );
    assert_eq!(r.fits_packed(), packed + 1);
    // Another material drops them all.
    assert!(r.sync_material(device, queue, 3, (4, 4), &pos).unwrap());
    assert!(r.sync_fits(device, queue, 9, &[maps]).unwrap());
    assert_eq!(r.fits_packed(), packed + 2);
}

/// A pack offered by a worker thread (`Renderer::offer_pack`) is the one the
/// next sync uploads for that fit: here a pack of a brighter fit, offered for
/// the darker one, shows the brighter fit's pixels; after the sync the offer
/// is used up, and a pack of another size is not taken.
#[test]
fn an_offered_pack_is_what_the_sync_uploads() {
    use svbrdf_inspector::gpu::FitPack;
    use svbrdf_inspector::model::{Observation, SvbrdfMaps, Vec3};
    let state = headless().expect("a wgpu adapter");
    let (device, queue) = (&state.device, &state.queue);
    let format = svbrdf_inspector::gpu::wgpu::TextureFormat::Rgba32Float;
    let mut r = Renderer::new(device, queue, format);
    let (_, p, dark) = small_renderer(device, queue);
    let bright = SvbrdfMaps::uniform(
        4,
        4,
        4.0,
        4.0,
        &svbrdf_inspector::model::WardParams {
            diffuse: [0.9; 3],
            ..p
        },
    );
    r.set_material(device, queue, 4, 4, &rerender::nominal_positions(&dark))
        .unwrap();
    let target = Target::new(device, 4, 4, format);
    let o = Observation {
        led_mm: Vec3::new(0.0, 0.0, 500.0),
        camera_mm: Vec3::new(0.0, 0.0, 640.0),
        weights: svbrdf_inspector::model::measurement::LUMINANCE_WEIGHTS,
        colour: None,
        bar: None,
    };
    let lit = spec(Show::FitA, Lighting::Observation(o));
    let dark = std::sync::Arc::new(dark);
    // A pack of another size is refused; the right size is taken.
    r.offer_pack(dark.clone(), FitPack::empty());
    r.offer_pack(dark.clone(), FitPack::new(&bright));
    r.sync_fits(device, queue, 1, std::slice::from_ref(&dark))
        .unwrap();
    let shown = draw_panel(&state, &mut r, &target, 0, &lit)[0];
    assert!((shown - 0.9).abs() < 2e-3, "offered pack not used: {shown}");
    // Used up: the next upload of the same maps packs them itself.
    let copy = std::sync::Arc::new((*dark).clone());
    r.sync_fits(device, queue, 2, &[copy]).unwrap();
    let shown = draw_panel(&state, &mut r, &target, 0, &lit)[0];
    assert!((shown - 0.5).abs() < 2e-3, "{shown}");
}

/// Issue 28: a colour image shown as one RGB entry: MEAS carries its three
/// channels as uploaded, the fit under its geometry is the CPU's RGB
/// reflectance factor (`Surface::reflectance_factor`) channel by channel, and
/// a pixel masked in one channel is masked.
#[test]
fn a_colour_image_renders_as_rgb() {
    let t = TempDir::new("gpu-rgb");
    let dirs = simulate(t.path(), 1, 16, 9, 0.01, false);
    let state = match headless() {
        Ok(s) => s,
        Err(e) => panic!("the GPU renderer needs a wgpu adapter (lavapipe in CI): {e}"),
    };
    let (device, queue) = (&state.device, &state.queue);
    let format = svbrdf_inspector::gpu::wgpu::TextureFormat::Rgba32Float;
    let mut renderer = Renderer::new(device, queue, format);
    let m = Material::load(&dirs[0], LoadOptions::default(), &mut |_| true).unwrap();
    let (gt, _) = read_fit(&dirs[0].join("fits/ground-truth")).unwrap();
    let (w, h) = (m.width, m.height);
    renderer
        .set_material(device, queue, w, h, &m.xyz_mm)
        .unwrap();
    renderer.set_fits(device, queue, &[&gt]).unwrap();
    let target = Target::new(device, w as u32, h as u32, format);
    let obs = rerender::observations(&m);
    let red = obs
        .iter()
        .position(|o| o.geometry.colour == Some(0))
        .expect("a poly image");
    let o = obs[red].geometry;
    let mut rgb = vec![[0.0f32; 3]; w * h];
    for (c, k) in (0..obs.len())
        .filter(|&k| obs[k].name.without_colour() == obs[red].name.without_colour())
        .map(|k| (obs[k].geometry.colour.unwrap(), k))
    {
        let mut v = vec![0.0; w * h];
        obs[k].values_into(&m, &mut v);
        for (p, x) in rgb.iter_mut().zip(v) {
            p[c] = x;
        }
    }
    rgb[5][1] = -1.0; // masked in green alone
    renderer.set_measured_rgb(queue, &rgb).unwrap();
    let mut lit = spec(Show::Measured, Lighting::Observation(o));
    lit.rgb = true;
    let gpu = draw_panel(&state, &mut renderer, &target, 0, &lit);
    for (i, p) in rgb.iter().enumerate() {
        if i == 5 {
            assert_eq!(gpu[4 * i + 3], 0.0, "masked in one channel: masked");
        } else {
            assert_eq!(&gpu[4 * i..4 * i + 3], p, "pixel {i}");
        }
    }
    assert!(rgb.iter().any(|p| p[0] != p[2]), "the channels differ");
    lit.left = Show::FitA;
    lit.right = Show::FitA;
    let gpu = draw_panel(&state, &mut renderer, &target, 1, &lit);
    let mut worst = 0.0f32;
    for c in 0..3 {
        let cpu: Vec<f32> = (0..w * h)
            .map(|i| {
                let x = m.xyz_mm[i];
                gt.surface(i)
                    .reflectance_factor((o.led_mm - x).normalize(), (o.camera_mm - x).normalize())
                    [c]
            })
            .collect();
        worst = worst.max(compare(&format!("RGB channel {c}"), &gpu, &cpu, c, &cpu));
    }
    println!("RGB fit panel vs CPU: worst relative difference {worst:.2e}");
}
