//! The exports' textures (docs/export.md#textures): 16-bit PNG, colour
//! sRGB-encoded, data linear, row 0 the top of the sample, each carrying our
//! marker; and their reader for the round trip.

use super::convert::PbrMaps;
use crate::io::markers::MARKER;
use crate::rerender::linear_to_srgb;
use std::f32::consts::PI;

/// One texture: its file name, channel count and 16-bit samples (row-major,
/// interleaved).
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// File name in the export folder.
    pub name: &'static str,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// 1 (grey), 3 (RGB) or 4 (RGBA).
    pub channels: usize,
    /// The samples.
    pub data: Vec<u16>,
}

/// [0, 1] to 16 bits, rounded.
#[inline]
#[must_use]
pub fn quantise(x: f32) -> u16 {
    (x.clamp(0.0, 1.0) * 65535.0).round() as u16
}

/// 16 bits to [0, 1].
#[inline]
#[must_use]
pub fn dequantise(v: u16) -> f32 {
    f32::from(v) / 65535.0
}

impl Texture {
    fn build(
        name: &'static str,
        maps: &PbrMaps,
        channels: usize,
        texel: impl Fn(usize) -> [f32; 4],
    ) -> Self {
        let n = maps.params.len();
        let mut data = Vec::with_capacity(n * channels);
        for i in 0..n {
            let t = texel(i);
            data.extend(t[..channels].iter().map(|&x| quantise(x)));
        }
        Self {
            name,
            width: maps.width,
            height: maps.height,
            channels,
            data,
        }
    }

    /// The PNG file (big-endian 16-bit samples, our marker in `Software`).
    #[must_use]
    pub fn png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            enc.set_color(match self.channels {
                1 => png::ColorType::Grayscale,
                3 => png::ColorType::Rgb,
                _ => png::ColorType::Rgba,
            });
            enc.set_depth(png::BitDepth::Sixteen);
            let _ = enc.add_text_chunk("Software".into(), MARKER.into());
            let bytes: Vec<u8> = self.data.iter().flat_map(|v| v.to_be_bytes()).collect();
            if let Ok(mut wr) = enc.write_header() {
                let _ = wr.write_image_data(&bytes);
            }
        }
        out
    }

    /// Reads a 16-bit PNG back (for the round trip); `None` if it is not one.
    #[must_use]
    pub fn read_png(name: &'static str, bytes: &[u8]) -> Option<Self> {
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = dec.read_info().ok()?;
        let info = reader.info();
        if info.bit_depth != png::BitDepth::Sixteen {
            return None;
        }
        let channels = match info.color_type {
            png::ColorType::Grayscale => 1,
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            _ => return None,
        };
        let (width, height) = (info.width as usize, info.height as usize);
        let mut buf = vec![0u8; reader.output_buffer_size()?];
        reader.next_frame(&mut buf).ok()?;
        let data = buf
            .chunks_exact(2)
            .take(width * height * channels)
            .map(|b| u16::from_be_bytes([b[0], b[1]]))
            .collect();
        Some(Self {
            name,
            width,
            height,
            channels,
            data,
        })
    }
}

/// Which texture (the union of what the formats use).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// Base colour, sRGB RGB.
    BaseColour,
    /// Tangent-space normal `(n + 1) / 2`, linear RGB.
    Normal,
    /// glTF's metallic-roughness: R 1 (unused), G roughness, B metallic 0.
    MetallicRoughness,
    /// Specular weight `s` in every channel (glTF reads A), linear RGBA.
    Specular,
    /// Specular colour `k / K` (K = `specularColorFactor`), sRGB RGB.
    SpecularColour,
    /// glTF's anisotropy: RG the direction `(cos, sin) / 2 + 1/2`, B the strength.
    Anisotropy,
    /// MaterialX `standard_surface`'s `specular_anisotropy`, `1 - alpha_b /
    /// alpha_t` (its roughness_anisotropy node's inverse), linear grey.
    AnisotropyStrength,
    /// Anisotropy rotation as a fraction of a full turn, linear grey.
    AnisotropyRotation,
    /// The normal-incidence specular reflectance `s f0`, sRGB RGB (USD).
    SpecularF0,
    /// `sqrt(sqrt(alpha_t alpha_b))`, linear grey: MaterialX's
    /// `specular_roughness` (with its anisotropy) and USD's isotropic one.
    RoughnessIsotropic,
}

impl Slot {
    /// Its file name.
    #[must_use]
    pub fn file(self) -> &'static str {
        match self {
            Self::BaseColour => "base_color.png",
            Self::Normal => "normal.png",
            Self::MetallicRoughness => "metallic_roughness.png",
            Self::Specular => "specular.png",
            Self::SpecularColour => "specular_color.png",
            Self::Anisotropy => "anisotropy.png",
            Self::AnisotropyStrength => "anisotropy_strength.png",
            Self::AnisotropyRotation => "anisotropy_rotation.png",
            Self::SpecularF0 => "specular_f0.png",
            Self::RoughnessIsotropic => "roughness_isotropic.png",
        }
    }

    /// The texture of `maps` for this slot.
    #[must_use]
    pub fn texture(self, maps: &PbrMaps) -> Texture {
        let p = &maps.params;
        let srgb = |c: [f32; 3]| {
            [
                linear_to_srgb(c[0]),
                linear_to_srgb(c[1]),
                linear_to_srgb(c[2]),
                1.0,
            ]
        };
        let name = self.file();
        match self {
            Self::BaseColour => Texture::build(name, maps, 3, |i| srgb(p[i].base)),
            Self::Normal => Texture::build(name, maps, 3, |i| {
                let n = maps.normal[i];
                [n[0] * 0.5 + 0.5, n[1] * 0.5 + 0.5, n[2] * 0.5 + 0.5, 1.0]
            }),
            Self::MetallicRoughness => Texture::build(name, maps, 3, |i| {
                [1.0, p[i].roughness_anisotropy().0, 0.0, 1.0]
            }),
            Self::Specular => Texture::build(name, maps, 4, |i| [p[i].specular; 4]),
            Self::SpecularColour => {
                let k = maps.specular_colour_scale() * crate::model::pbr::DIELECTRIC_F0;
                Texture::build(name, maps, 3, |i| srgb(p[i].f0.map(|f| f / k)))
            }
            Self::Anisotropy => Texture::build(name, maps, 3, |i| {
                let (s, c) = maps.rotation[i].sin_cos();
                [
                    c * 0.5 + 0.5,
                    s * 0.5 + 0.5,
                    p[i].roughness_anisotropy().1,
                    1.0,
                ]
            }),
            Self::AnisotropyStrength => Texture::build(name, maps, 1, |i| {
                let (at, ab) = p[i].alpha;
                [(1.0 - ab / at.max(1e-6)).clamp(0.0, 0.98); 4]
            }),
            Self::AnisotropyRotation => {
                Texture::build(name, maps, 1, |i| [maps.rotation[i] / (2.0 * PI); 4])
            }
            Self::SpecularF0 => {
                Texture::build(name, maps, 3, |i| srgb(p[i].f0.map(|f| f * p[i].specular)))
            }
            Self::RoughnessIsotropic => Texture::build(name, maps, 1, |i| {
                [(p[i].alpha.0 * p[i].alpha.1).sqrt().sqrt(); 4]
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::convert::NEUTRAL;
    use crate::model::pbr::PbrParams;

    fn one_pixel(alpha: (f32, f32)) -> PbrMaps {
        PbrMaps {
            width: 1,
            height: 1,
            width_mm: 1.0,
            height_mm: 1.0,
            params: vec![PbrParams { alpha, ..NEUTRAL }],
            rotation: vec![0.7],
            normal: vec![[0.0, 0.0, 1.0]],
            invalid: 0,
        }
    }

    #[test]
    fn materialx_roughness_and_anisotropy_give_the_widths_back() {
        // MaterialX's roughness_anisotropy: alpha_x = rho^2 / sqrt(1 - a),
        // alpha_y = rho^2 sqrt(1 - a).
        for alpha in [(0.3, 0.1), (0.5, 0.5), (0.08, 0.02)] {
            let maps = one_pixel(alpha);
            let rho = dequantise(Slot::RoughnessIsotropic.texture(&maps).data[0]);
            let a = dequantise(Slot::AnisotropyStrength.texture(&maps).data[0]);
            let r2 = rho * rho;
            let (ax, ay) = (r2 / (1.0 - a).sqrt(), r2 * (1.0 - a).sqrt());
            assert!(
                (ax - alpha.0).abs() < 2e-4 && (ay - alpha.1).abs() < 2e-4,
                "{alpha:?}: {ax} {ay}"
            );
        }
        // The rotation as a fraction of a turn; glTF's direction as (cos, sin).
        let maps = one_pixel((0.3, 0.1));
        let turn = dequantise(Slot::AnisotropyRotation.texture(&maps).data[0]);
        assert!((turn * 2.0 * PI - 0.7).abs() < 1e-4);
        let dir = Slot::Anisotropy.texture(&maps).data;
        let (c, s) = (
            dequantise(dir[0]) * 2.0 - 1.0,
            dequantise(dir[1]) * 2.0 - 1.0,
        );
        assert!((s.atan2(c) - 0.7).abs() < 1e-4);
    }
}
