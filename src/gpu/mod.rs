//! The GPU re-renderer of the compare view: `shaders/panel.wgsl` (appended to
//! the model library `shaders/ward.wgsl`) draws one panel per pass: the measured
//! image, a fit under a measured observation (the measurement model of docs/model.md#measurement-model)
//! or under a free point light (radiance), or an error heat map, with zoom, pan,
//! exposure, tone mapping and a wipe between two of them.
//!
//! Maps live on the GPU as textures: albedos, F0 and validity in half floats
//! (their precision is far below the measurement noise), lobe widths, angles and
//! normals in f32 (narrow lobes are sensitive to them); per-pixel positions in
//! f32. The same [`Renderer`] draws inside egui (through `ui::panel_callback::PanelCallback`, an
//! egui-wgpu paint callback in `ui`) and off screen (tests, `bench`).

use crate::model::{Lighting, Observation};
use crate::model::{SvbrdfMaps, Vec3};
use eframe::egui_wgpu;
pub use eframe::wgpu;
use half::f16;
use wgpu::util::DeviceExt;

/// The WGSL source of the panel pipeline: the model library, then the panel.
pub const SHADER: &str = concat!(
    include_str!("../../shaders/ward.wgsl"),
    "\n",
    include_str!("../../shaders/panel.wgsl")
);

pub mod device;
mod display;
mod fit_pack;
mod panel;
mod renderer;
mod target;

pub use device::wait;
pub use display::{inferno, inferno8, pixel_at, screen_of_pixel, view_rect};
pub use fit_pack::FitPack;
pub use panel::{ErrorMeasure, PanelSpec, PanelUniform, Show, Tone};
#[allow(clippy::wildcard_imports)]
use renderer::*;
pub use renderer::{GpuError, MAX_PANELS, Renderer};
pub use target::{Target, headless};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uniform_block_matches_the_wgsl_layout() {
        // 8 vec4 and the bar's 4 corners of 16 bytes, in the order of `struct Panel`.
        assert_eq!(std::mem::size_of::<PanelUniform>(), 12 * 16);
        let module = naga::front::wgsl::parse_str(SHADER).expect("panel shader parses");
        let panel = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Panel"))
            .expect("struct Panel");
        match &panel.1.inner {
            naga::TypeInner::Struct { members, span } => {
                assert_eq!(*span as usize, std::mem::size_of::<PanelUniform>());
                let names: Vec<_> = members.iter().map(|m| m.name.clone().unwrap()).collect();
                assert_eq!(
                    names,
                    [
                        "view", "light", "camera", "weights", "tone", "meas", "modes", "size",
                        "bar"
                    ]
                );
            }
            other => panic!("Panel is {other:?}"),
        }
    }

    #[test]
    fn view_fits_the_image_and_maps_pixels_back() {
        // A 200 x 100 image in a 400 x 400 panel: width fits, height centred.
        let v = view_rect((400.0, 400.0), 200, 100, (0.5, 0.5), 1.0);
        assert_eq!(v, [0.0, -0.5, 1.0, 2.0]);
        assert_eq!(pixel_at(v, (0.0, 0.25), 200, 100), Some((0, 0)));
        assert_eq!(pixel_at(v, (0.999, 0.74), 200, 100), Some((199, 98)));
        assert_eq!(pixel_at(v, (0.5, 0.1), 200, 100), None);
        // Zoom 4 about the centre shows a quarter of the width.
        let z = view_rect((400.0, 400.0), 200, 100, (0.5, 0.5), 4.0);
        assert!((z[2] - 0.25).abs() < 1e-6 && (z[0] - 0.375).abs() < 1e-6);
    }

    #[test]
    fn inferno_runs_dark_to_bright() {
        let lum = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        let mut last = -1.0;
        for k in 0..=20 {
            let l = lum(inferno(k as f32 / 20.0));
            assert!(l > last, "not increasing at {k}");
            last = l;
        }
        assert!(lum(inferno(0.0)) < 0.01 && lum(inferno(1.0)) > 0.9);
        assert_eq!(inferno(f32::NAN), inferno(0.0));
    }

    #[test]
    fn a_pixel_maps_to_the_screen_and_back() {
        // Zoomed 3x about (0.4, 0.6) on a 64 x 48 material in a square panel.
        let view = view_rect((300.0, 300.0), 64, 48, (0.4, 0.6), 3.0);
        for (c, r) in [(25, 28), (20, 30), (30, 26)] {
            let frag = screen_of_pixel(view, (c, r), 64, 48).unwrap();
            assert_eq!(pixel_at(view, frag, 64, 48), Some((c, r)), "{frag:?}");
        }
        assert_eq!(screen_of_pixel(view, (64, 0), 64, 48), None);
    }

    #[test]
    fn error_measures() {
        assert!((ErrorMeasure::Absolute.of(0.3, 0.5) - 0.2).abs() < 1e-7);
        assert!((ErrorMeasure::Squared.of(0.3, 0.5) - 0.04).abs() < 1e-7);
        assert!((ErrorMeasure::Relative.of(0.3, 0.5) - 0.4).abs() < 1e-6);
        assert_eq!(ErrorMeasure::Absolute.title("REF", "MEAS"), "|REF − MEAS|");
        assert_eq!(ErrorMeasure::Squared.title("REF", "MEAS"), "(REF − MEAS)²");
        assert_eq!(
            ErrorMeasure::Relative.title("OURS", "REF"),
            "|OURS − REF| / REF"
        );
        // The defaults read the same error: 0.05 absolute is 0.0025 squared.
        let abs = ErrorMeasure::Absolute.default_scale();
        assert!((ErrorMeasure::Squared.default_scale() - abs * abs).abs() < 1e-9);
        assert_eq!(ErrorMeasure::Squared.readout(0.000_123), "1.23e-4");
        assert_eq!(ErrorMeasure::Absolute.readout(0.0123), "0.0123");
    }

    #[test]
    fn packing_keeps_validity_and_the_frame() {
        let p = crate::model::WardParams {
            diffuse: [0.4, 0.3, 0.2],
            specular: [0.1; 3],
            f0: 0.5,
            sigma_x: 0.03,
            sigma_y: 0.2,
        };
        let mut maps = SvbrdfMaps::uniform(4, 3, 4.0, 3.0, &p);
        // A ramp along x: slope 0.5 mm/mm at a 1 mm pitch.
        for (i, h) in maps.height_map_mm.iter_mut().enumerate() {
            *h = 0.5 * (i % 4) as f32;
        }
        let mut validity = vec![1.0; 12];
        validity[5] = 0.0;
        maps.validity = Some(validity);
        let pack = FitPack::new(&maps);
        assert_eq!(pack.diffuse[4 * 5 + 3].to_f32(), 0.0);
        assert_eq!(pack.diffuse[3].to_f32(), 1.0);
        for i in [0, 5, 6] {
            let f = maps.frame(i);
            assert_eq!(&pack.lobe[4 * i..4 * i + 4], &[f.t.x, f.t.y, f.t.z, 0.03]);
            assert_eq!(&pack.normal[4 * i..4 * i + 4], &[f.n.x, f.n.y, f.n.z, 0.2]);
        }
        assert!((pack.specular[3].to_f32() - 0.5).abs() < 1e-3);
    }
}
