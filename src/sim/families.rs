//! Material families of the virtual scanner (docs/fitting.md#simulator): woven fabrics (plain, twill,
//! satin) with anisotropy along the threads and thread-scale height, knits,
//! leather, brushed metal, coated plastic, and maps derived from real PBR texture
//! sets (see [`super::texture_sets`]). Each family draws its parameters from a
//! seeded generator, so a seed fixes the maps.

use super::rng::{Rng, fbm, uniform};
use super::texture_sets;
use crate::model::ward::{SIGMA_MAX, SIGMA_MIN};
use crate::model::{SvbrdfMaps, Vec3};
use std::f32::consts::{FRAC_PI_2, PI};

/// A family of simulated materials.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// Plain weave (1/1).
    PlainWeave,
    /// Twill (2/2, diagonal ribs).
    Twill,
    /// Satin (5-harness, long floats).
    Satin,
    /// Weft knit (V-shaped loops).
    Knit,
    /// Grained leather.
    Leather,
    /// Brushed metal.
    BrushedMetal,
    /// From the ambientCG rusty metal set (Metal053C).
    RustyMetal,
    /// From the ambientCG onyx set (Onyx003).
    Onyx,
    /// Coated (lacquered) plastic.
    CoatedPlastic,
}

impl Family {
    /// The order in which a set cycles through the families.
    pub const ALL: [Family; 9] = [
        Family::PlainWeave,
        Family::Twill,
        Family::Satin,
        Family::Knit,
        Family::Leather,
        Family::BrushedMetal,
        Family::RustyMetal,
        Family::Onyx,
        Family::CoatedPlastic,
    ];

    /// A short name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::PlainWeave => "plain weave",
            Self::Twill => "twill",
            Self::Satin => "satin",
            Self::Knit => "knit",
            Self::Leather => "leather",
            Self::BrushedMetal => "brushed metal",
            Self::RustyMetal => "rusty metal (ambientCG Metal053C)",
            Self::Onyx => "onyx (ambientCG Onyx003)",
            Self::CoatedPlastic => "coated plastic",
        }
    }

    /// The `fabric type` line of `matXXXX.txt`.
    #[must_use]
    pub fn fabric_type(self) -> &'static str {
        match self {
            Self::PlainWeave | Self::Twill | Self::Satin => "woven",
            Self::Knit => "knitted",
            Self::Leather => "leather",
            Self::BrushedMetal | Self::RustyMetal => "metal",
            Self::Onyx => "stone",
            Self::CoatedPlastic => "plastic",
        }
    }
}

pub use super::rig::SAMPLE_MM;

fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let c = v * s;
    let x = c * (1.0 - ((h6 % 2.0) - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

fn scale(c: [f32; 3], s: f32) -> [f32; 3] {
    [
        (c[0] * s).clamp(0.0, 1.0),
        (c[1] * s).clamp(0.0, 1.0),
        (c[2] * s).clamp(0.0, 1.0),
    ]
}

/// Per-pixel values a family produces before normals are derived.
struct Texel {
    diffuse: [f32; 3],
    specular: [f32; 3],
    f0: f32,
    sigma: [f32; 2],
    alpha: f32,
    height_mm: f32,
}

pub use crate::model::frame::wrap_alpha;

fn build(
    size: usize,
    texel: impl Fn(usize, usize) -> Texel,
    normal_noise: f32,
    seed: u64,
) -> SvbrdfMaps {
    let n = size * size;
    let mut m = SvbrdfMaps {
        width: size,
        height: size,
        width_mm: SAMPLE_MM,
        height_mm: SAMPLE_MM,
        diffuse: Vec::with_capacity(n),
        specular: Vec::with_capacity(n),
        f0: Vec::with_capacity(n),
        sigma: Vec::with_capacity(n),
        normal: vec![[0.0, 0.0, 1.0]; n],
        alpha: Vec::with_capacity(n),
        height_map_mm: Vec::with_capacity(n),
        validity: None,
        uncertainty: None,
        colour_uncertainty: None,
    };
    for row in 0..size {
        for col in 0..size {
            let t = texel(col, row);
            m.diffuse.push(t.diffuse.map(|x| x.clamp(0.0, 1.0)));
            m.specular.push(t.specular.map(|x| x.max(0.0)));
            m.f0.push(t.f0.clamp(0.005, 0.98));
            m.sigma
                .push(t.sigma.map(|s| s.clamp(SIGMA_MIN * 1.5, SIGMA_MAX)));
            m.alpha.push(wrap_alpha(t.alpha));
            m.height_map_mm.push(t.height_mm);
        }
    }
    // Shading normals follow the heightmap (the surface the scanner sees), with a
    // little fibre-scale jitter.
    let (px, py) = (m.pitch_x_mm(), m.pitch_y_mm());
    for i in 0..n {
        let (col, row) = (i % size, i / size);
        let g = crate::model::frame::geometric_normal(&m.height_map_mm, size, col, row, px, py);
        let j = Vec3::new(
            (uniform(seed, 2 * i as u64) - 0.5) * normal_noise,
            (uniform(seed, 2 * i as u64 + 1) - 0.5) * normal_noise,
            0.0,
        );
        let nn = (g + j).normalize();
        let nn = if nn.z < 0.2 {
            Vec3::new(nn.x, nn.y, 0.2).normalize()
        } else {
            nn
        };
        m.normal[i] = nn.to_array();
    }
    m
}

fn woven(size: usize, rng: &mut Rng, kind: Family) -> SvbrdfMaps {
    let period = (size as f32 / 14.0).max(4.0);
    let hue = rng.next_f32();
    let warp = hsv(hue, rng.range(0.3, 0.8), rng.range(0.25, 0.7));
    let weft = hsv(
        hue + rng.range(-0.15, 0.15),
        rng.range(0.2, 0.8),
        rng.range(0.25, 0.7),
    );
    let spec = rng.range(0.6, 1.6);
    let f0 = rng.range(0.035, 0.06);
    let (s_along, s_across) = (rng.range(0.06, 0.14), rng.range(0.3, 0.55));
    let thread_h = rng.range(0.35, 0.7);
    let seed = rng.seed();
    build(
        size,
        |col, row| {
            let (x, y) = (col as f32 / period, row as f32 / period);
            let (i, j) = (x.floor() as i64, y.floor() as i64);
            let (u, v) = (x - x.floor(), y - y.floor());
            let warp_up = match kind {
                Family::PlainWeave => (i + j).rem_euclid(2) == 0,
                Family::Twill => (i + j).rem_euclid(4) < 2,
                _ => (3 * i + j).rem_euclid(5) != 0,
            };
            let thread_var =
                0.85 + 0.3 * uniform(seed, (if warp_up { i } else { j + 100_000 }) as u64);
            // Across-thread profile (a rounded yarn) and a dip where the yarn dives.
            let (across, along) = if warp_up { (u, v) } else { (v, u) };
            let profile = (PI * across).sin().max(0.0).sqrt();
            let dive = 0.65 + 0.35 * (PI * along).sin();
            Texel {
                diffuse: scale(if warp_up { warp } else { weft }, thread_var),
                specular: [spec; 3],
                f0,
                sigma: [s_along, s_across],
                // Warp threads run along the image columns (y), weft along rows (x).
                alpha: if warp_up { -FRAC_PI_2 } else { 0.0 },
                height_mm: thread_h * profile * dive,
            }
        },
        0.05,
        seed,
    )
}

fn knit(size: usize, rng: &mut Rng) -> SvbrdfMaps {
    let period = (size as f32 / 12.0).max(4.0);
    let colour = hsv(rng.next_f32(), rng.range(0.3, 0.9), rng.range(0.3, 0.75));
    let spec = rng.range(0.5, 1.2);
    let (s_along, s_across) = (rng.range(0.08, 0.15), rng.range(0.3, 0.5));
    let h = rng.range(0.4, 0.7);
    let seed = rng.seed();
    build(
        size,
        |col, row| {
            let (x, y) = (col as f32 / period, row as f32 / (period * 1.2));
            let (u, v) = (x - x.floor(), y - y.floor());
            // Two legs of a V per cell: the left leg leans one way, the right the other.
            let left = u < 0.5;
            let lu = if left { u * 2.0 } else { (u - 0.5) * 2.0 };
            let centre = if left {
                0.5 + 0.35 * (v - 0.5)
            } else {
                0.5 - 0.35 * (v - 0.5)
            };
            let d = ((lu - centre) * 2.2).abs().min(1.0);
            let profile = (1.0 - d * d).max(0.0).sqrt();
            let var = 0.9 + 0.2 * fbm(seed, x * 2.0, y * 2.0, 2);
            Texel {
                diffuse: scale(colour, var * (0.7 + 0.3 * profile)),
                specular: [spec; 3],
                f0: 0.045,
                sigma: [s_along, s_across],
                alpha: if left {
                    FRAC_PI_2 - 0.35
                } else {
                    -FRAC_PI_2 + 0.35
                },
                height_mm: h * profile,
            }
        },
        0.05,
        seed,
    )
}

fn leather(size: usize, rng: &mut Rng) -> SvbrdfMaps {
    let base = hsv(
        rng.range(0.03, 0.11),
        rng.range(0.4, 0.8),
        rng.range(0.15, 0.45),
    );
    let sigma = rng.range(0.2, 0.35);
    let spec = rng.range(0.4, 1.0);
    let grain = size as f32 / rng.range(20.0, 40.0);
    let seed = rng.seed();
    build(
        size,
        |col, row| {
            let (x, y) = (col as f32 / grain, row as f32 / grain);
            let n = fbm(seed, x, y, 4);
            let cells = (n * 6.0).fract();
            let crease = (1.0 - (cells - 0.5).abs() * 8.0).max(0.0);
            Texel {
                diffuse: scale(base, 0.8 + 0.4 * n - 0.3 * crease),
                specular: [spec; 3],
                f0: 0.04,
                sigma: [sigma * (1.0 + 0.3 * crease); 2],
                alpha: 0.0,
                height_mm: 0.06 * n - 0.03 * crease,
            }
        },
        0.02,
        seed,
    )
}

fn brushed_metal(size: usize, rng: &mut Rng) -> SvbrdfMaps {
    let tints = [
        [0.95, 0.93, 0.88],
        [1.0, 0.78, 0.34],
        [0.95, 0.64, 0.54],
        [0.91, 0.92, 0.92],
    ];
    let tint = tints[(rng.next_f32() * 4.0) as usize % 4];
    let f0 = rng.range(0.55, 0.9);
    let angle = rng.range(-FRAC_PI_2, FRAC_PI_2);
    let (s_along, s_across) = (rng.range(0.02, 0.05), rng.range(0.15, 0.35));
    let seed = rng.seed();
    let (ca, sa) = (angle.cos(), angle.sin());
    build(
        size,
        |col, row| {
            // Brush strokes run along the tangent: value noise stretched along it.
            let (x, y) = (col as f32, -(row as f32));
            let along = x * ca + y * sa;
            let across = -x * sa + y * ca;
            let streak = fbm(seed, along * 0.02, across * 0.8, 3);
            Texel {
                diffuse: [0.02; 3],
                specular: tint.map(|t| t * (0.9 + 0.1 * streak)),
                f0,
                sigma: [s_along * (0.8 + 0.4 * streak), s_across],
                alpha: angle,
                height_mm: 0.004 * streak,
            }
        },
        0.005,
        seed,
    )
}

fn coated_plastic(size: usize, rng: &mut Rng) -> SvbrdfMaps {
    let colour = hsv(rng.next_f32(), rng.range(0.5, 0.95), rng.range(0.3, 0.85));
    let sigma = rng.range(0.04, 0.12);
    let seed = rng.seed();
    build(
        size,
        |col, row| {
            let peel = fbm(seed, col as f32 * 0.15, row as f32 * 0.15, 3);
            Texel {
                diffuse: scale(colour, 0.95 + 0.1 * peel),
                specular: [1.0; 3],
                f0: 0.045,
                sigma: [sigma; 2],
                alpha: 0.0,
                height_mm: 0.01 * peel,
            }
        },
        0.01,
        seed,
    )
}

/// Generates the ground-truth maps of a material of `family`, `size` pixels square.
#[must_use]
pub fn generate(family: Family, size: usize, seed: u64) -> SvbrdfMaps {
    let mut rng = Rng::new(seed);
    match family {
        Family::PlainWeave | Family::Twill | Family::Satin => woven(size, &mut rng, family),
        Family::Knit => knit(size, &mut rng),
        Family::Leather => leather(size, &mut rng),
        Family::BrushedMetal => brushed_metal(size, &mut rng),
        Family::CoatedPlastic => coated_plastic(size, &mut rng),
        Family::RustyMetal => {
            texture_sets::maps(texture_sets::TextureSet::RustyMetal, size, &mut rng)
        }
        Family::Onyx => texture_sets::maps(texture_sets::TextureSet::Onyx, size, &mut rng),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_4;

    #[test]
    fn every_family_gives_valid_maps_deterministically() {
        for f in Family::ALL {
            let a = generate(f, 24, 5);
            assert_eq!(a.check(), Ok(()), "{}", f.name());
            assert_eq!(a, generate(f, 24, 5), "{}", f.name());
            assert_ne!(a, generate(f, 24, 6), "{}", f.name());
        }
    }

    #[test]
    fn wrap_alpha_stays_in_range() {
        for k in -40..40 {
            let a = wrap_alpha(k as f32 * 0.3);
            assert!((-FRAC_PI_2..FRAC_PI_2).contains(&a), "{a}");
        }
        assert!((wrap_alpha(FRAC_PI_2) + FRAC_PI_2).abs() < 1e-6);
        assert!((wrap_alpha(FRAC_PI_4) - FRAC_PI_4).abs() < 1e-6);
    }
}
