//! Ground-truth maps derived from real PBR texture sets (ambientCG Metal053C and
//! Onyx003, CC0; downsampled copies are embedded from `assets/ambientcg`).
//!
//! The sets are authored metallic/roughness maps, not Ward fits, so they are
//! converted: albedo is sRGB-decoded; diffuse = albedo (1 - metallic); F0 = 0.04
//! for dielectrics, and for metals the brightest albedo channel (the specular
//! colour then carries the tint, normalised so a_s F0 <= 1); Ward sigma =
//! roughness^2 (GGX's alpha, which has about the same lobe width); normals from
//! the normal map (+Y up, as our y); height from the displacement map (0.3 mm
//! full range). A random crop and a random turn per material make each seed differ.

use super::rng::Rng;
use crate::model::SvbrdfMaps;
use crate::model::ward::{SIGMA_MAX, SIGMA_MIN};

/// The two embedded sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TextureSet {
    /// Metal053C.
    RustyMetal,
    /// Onyx003.
    Onyx,
}

struct Raw {
    albedo: &'static [u8],
    normal: &'static [u8],
    roughness: &'static [u8],
    displacement: &'static [u8],
    metallic: Option<&'static [u8]>,
}

fn raw(set: TextureSet) -> Raw {
    match set {
        TextureSet::RustyMetal => Raw {
            albedo: include_bytes!("../../assets/ambientcg/rustymetal_Metal053C/albedo.png"),
            normal: include_bytes!("../../assets/ambientcg/rustymetal_Metal053C/normal.png"),
            roughness: include_bytes!("../../assets/ambientcg/rustymetal_Metal053C/roughness.png"),
            displacement: include_bytes!(
                "../../assets/ambientcg/rustymetal_Metal053C/displacement.png"
            ),
            metallic: Some(include_bytes!(
                "../../assets/ambientcg/rustymetal_Metal053C/metallic.png"
            )),
        },
        TextureSet::Onyx => Raw {
            albedo: include_bytes!("../../assets/ambientcg/onyx_Onyx003/albedo.png"),
            normal: include_bytes!("../../assets/ambientcg/onyx_Onyx003/normal.png"),
            roughness: include_bytes!("../../assets/ambientcg/onyx_Onyx003/roughness.png"),
            displacement: include_bytes!("../../assets/ambientcg/onyx_Onyx003/displacement.png"),
            metallic: None,
        },
    }
}

/// An 8-bit image as floats in [0, 1], `channels` per pixel.
struct Plane {
    width: usize,
    height: usize,
    channels: usize,
    data: Vec<f32>,
}

fn decode(bytes: &[u8], channels: usize) -> Plane {
    // The embedded assets are ours and known good; a decoding failure is a build
    // defect, caught by the family test.
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .expect("embedded texture asset decodes");
    let (width, height) = (img.width() as usize, img.height() as usize);
    let data: Vec<f32> = if channels == 3 {
        img.to_rgb8()
            .into_raw()
            .into_iter()
            .map(|b| f32::from(b) / 255.0)
            .collect()
    } else {
        img.to_luma8()
            .into_raw()
            .into_iter()
            .map(|b| f32::from(b) / 255.0)
            .collect()
    };
    Plane {
        width,
        height,
        channels,
        data,
    }
}

impl Plane {
    fn sample(&self, u: f32, v: f32, c: usize) -> f32 {
        let x = (u * self.width as f32 - 0.5).clamp(0.0, (self.width - 1) as f32);
        let y = (v * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let at = |xx: usize, yy: usize| self.data[(yy * self.width + xx) * self.channels + c];
        (at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx) * (1.0 - fy)
            + (at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx) * fy
    }
}

/// sRGB-encoded [0, 1] to linear (the inverse of
/// [`crate::rerender::linear_to_srgb`]).
#[must_use]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The converted maps of a set at `size` pixels, cropped and turned by `rng`.
#[must_use]
pub fn maps(set: TextureSet, size: usize, rng: &mut Rng) -> SvbrdfMaps {
    let r = raw(set);
    let albedo = decode(r.albedo, 3);
    let normal = decode(r.normal, 3);
    let rough = decode(r.roughness, 1);
    let disp = decode(r.displacement, 1);
    let metal = r.metallic.map(|m| decode(m, 1));
    // A crop of 60 to 100 % of the texture, and one of four quarter turns.
    let crop = rng.range(0.6, 1.0);
    let (u0, v0) = (rng.range(0.0, 1.0 - crop), rng.range(0.0, 1.0 - crop));
    let turn = (rng.next_f32() * 4.0) as u32 % 4;
    let n = size * size;
    let mut m = SvbrdfMaps::uniform(
        size,
        size,
        super::rig::SAMPLE_MM,
        super::rig::SAMPLE_MM,
        &crate::model::WardParams {
            diffuse: [0.0; 3],
            specular: [1.0; 3],
            f0: 0.04,
            sigma_x: 0.2,
            sigma_y: 0.2,
        },
    );
    for i in 0..n {
        let (col, row) = (i % size, i / size);
        let (a, b) = (
            (col as f32 + 0.5) / size as f32,
            (row as f32 + 0.5) / size as f32,
        );
        let (a, b) = match turn {
            0 => (a, b),
            1 => (b, 1.0 - a),
            2 => (1.0 - a, 1.0 - b),
            _ => (1.0 - b, a),
        };
        let (u, v) = (u0 + a * crop, v0 + b * crop);
        let alb = [0, 1, 2].map(|c| srgb_to_linear(albedo.sample(u, v, c)));
        let met = metal.as_ref().map_or(0.0, |p| p.sample(u, v, 0));
        let f0_metal = alb[0].max(alb[1]).max(alb[2]).clamp(0.2, 0.95);
        let f0 = 0.04 * (1.0 - met) + f0_metal * met;
        m.diffuse[i] = alb.map(|x| (x * (1.0 - met)).clamp(0.0, 1.0));
        // Specular colour: white for dielectrics, the albedo's tint for metals,
        // scaled so that a_s F0 stays <= 1.
        m.specular[i] = alb.map(|x| (1.0 - met) + met * (x / f0_metal).min(1.0 / f0));
        m.f0[i] = f0.clamp(0.01, 0.98);
        let r2 = rough.sample(u, v, 0).powi(2);
        m.sigma[i] = [r2.clamp(SIGMA_MIN * 2.0, SIGMA_MAX); 2];
        // Tangent-space normal map, rotated with the turn so it stays consistent.
        let (nx, ny, nz) = (
            normal.sample(u, v, 0) * 2.0 - 1.0,
            normal.sample(u, v, 1) * 2.0 - 1.0,
            normal.sample(u, v, 2) * 2.0 - 1.0,
        );
        let (nx, ny) = match turn {
            0 => (nx, ny),
            1 => (-ny, nx),
            2 => (-nx, -ny),
            _ => (ny, -nx),
        };
        let nn = crate::model::Vec3::new(nx, ny, nz.max(0.2)).normalize();
        m.normal[i] = nn.to_array();
        m.height_map_mm[i] = 0.3 * disp.sample(u, v, 0);
    }
    m
}
