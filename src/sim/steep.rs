//! Steep geometry (docs/fitting.md#simulator): shapes whose normals reach the rim of the visible
//! hemisphere, in place of a family's gentle thread-scale relief. The ridges'
//! profile is shared by the scanner layout ([`apply`]) and the directional
//! captures ([`super::capture`]).

use crate::model::{SvbrdfMaps, Vec3};

/// The ridges' steepest flank in degrees.
pub const RIDGE_FLANK_DEG: f32 = 80.0;

/// The shape of a simulated scanner material.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Geometry {
    /// The family's own relief (threads, grain, brushing).
    #[default]
    Family,
    /// Three threads along y across the sample, each a cylinder's cross-section
    /// cut where its flank reaches [`RIDGE_FLANK_DEG`]; they shadow each other.
    Ridges,
    /// A hemisphere (radius 0.45 of the sample's width) on the flat sample:
    /// every normal of the visible hemisphere.
    Dome,
}

impl Geometry {
    /// The names `simulate --geometry` takes.
    pub const NAMES: [&'static str; 3] = ["family", "ridges", "dome"];

    /// By name (`family`, `ridges`, `dome`).
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "family" => Some(Self::Family),
            "ridges" => Some(Self::Ridges),
            "dome" => Some(Self::Dome),
            _ => None,
        }
    }
}

/// The ridges' height above their lowest point and slope dh/dx at position `x`
/// (any unit) for threads of width `period` side by side, the first centred at
/// `period / 2`.
#[must_use]
pub fn ridge(x: f32, period: f32) -> (f32, f32) {
    let r = period / (2.0 * RIDGE_FLANK_DEG.to_radians().sin());
    let d = x - period * (x / period).floor() - period / 2.0;
    let h = (r * r - d * d).max(1e-6).sqrt();
    (h, -d / h)
}

/// The steepest a simulated normal gets: 87 degrees from the sample's normal.
const MIN_NORMAL_Z: f32 = 0.05;

/// Replaces the relief of `maps` (heights and normals) by `geometry`; the
/// reflectance maps stay. The normals are the shape's own (no fibre jitter).
pub fn apply(maps: &mut SvbrdfMaps, geometry: Geometry) {
    if geometry == Geometry::Family {
        return;
    }
    let (w, h) = (maps.width, maps.height);
    let (px, py) = (maps.pitch_x_mm(), maps.pitch_y_mm());
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let x = (col as f32 + 0.5) * px;
            let y = (row as f32 + 0.5) * py;
            let (height, normal) = match geometry {
                Geometry::Family => continue,
                Geometry::Ridges => {
                    let period = maps.width_mm / 3.0;
                    let (hh, slope) = ridge(x, period);
                    let base = ridge(0.0, period).0;
                    (hh - base, Vec3::new(-slope, 0.0, 1.0))
                }
                Geometry::Dome => {
                    let radius = 0.45 * maps.width_mm;
                    let (dx, dy) = (x - 0.5 * maps.width_mm, 0.5 * maps.height_mm - y);
                    let r2 = dx * dx + dy * dy;
                    if r2 < radius * radius {
                        let z = (radius * radius - r2).sqrt();
                        (z, Vec3::new(dx, dy, z.max(MIN_NORMAL_Z * radius)))
                    } else {
                        (0.0, Vec3::Z)
                    }
                }
            };
            maps.height_map_mm[i] = height;
            maps.normal[i] = normal.normalize().to_array();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WardParams;

    fn flat(n: usize) -> SvbrdfMaps {
        let p = WardParams {
            diffuse: [0.5; 3],
            specular: [0.2; 3],
            f0: 0.05,
            sigma_x: 0.2,
            sigma_y: 0.2,
        };
        SvbrdfMaps::uniform(n, n, 35.0, 35.0, &p)
    }

    #[test]
    fn ridges_reach_80_degree_flanks_and_agree_with_their_heights() {
        let mut m = flat(96);
        apply(&mut m, Geometry::Ridges);
        let steepest = m
            .normal
            .iter()
            .map(|n| n[2].acos().to_degrees())
            .fold(0.0, f32::max);
        // Pixel centres sample the flank short of the cusp (96 px, 32 per thread).
        assert!((70.0..=80.5).contains(&steepest), "{steepest}");
        // The normal is the height field's: n_x / n_z = -dh/dx (central differences).
        let pitch = m.pitch_x_mm();
        for col in [5, 20, 40, 70] {
            let row = 10;
            let i = row * 96 + col;
            let dh = (m.height_map_mm[i + 1] - m.height_map_mm[i - 1]) / (2.0 * pitch);
            let n = m.normal[i];
            assert!(
                (n[0] / n[2] + dh).abs() < 0.05 * (1.0 + dh.abs()),
                "{col}: {n:?} {dh}"
            );
            assert_eq!(n[1], 0.0);
        }
        assert!(m.height_map_mm.iter().all(|&h| h >= 0.0));
        assert!(m.check().is_ok());
    }

    #[test]
    fn a_dome_covers_the_hemisphere_and_leaves_the_plane_flat() {
        let mut m = flat(64);
        apply(&mut m, Geometry::Dome);
        let zen: Vec<f32> = m.normal.iter().map(|n| n[2].acos().to_degrees()).collect();
        assert!(zen.iter().copied().fold(0.0, f32::max) > 75.0);
        assert_eq!(m.normal[0], [0.0, 0.0, 1.0]);
        assert_eq!(m.height_map_mm[0], 0.0);
        // The centre points up and is the highest point.
        let c = 32 * 64 + 32;
        assert!(zen[c] < 3.0);
        let top = m.height_map_mm.iter().copied().fold(0.0, f32::max);
        assert!((m.height_map_mm[c] - top).abs() < 0.05 * top);
        // Right of the centre the normal leans right (+x), above it up (+y).
        assert!(m.normal[c + 10][0] > 0.2 && m.normal[c - 10 * 64][1] > 0.2);
        assert!(m.check().is_ok());
    }

    #[test]
    fn family_geometry_changes_nothing() {
        let mut m = flat(16);
        m.height_map_mm[3] = 0.1;
        let before = m.clone();
        apply(&mut m, Geometry::Family);
        assert_eq!(m, before);
    }
}
