//! Ground-truth BRDFs that are not the fitted model, so that the simulator leaves
//! the closed loop: GGX (Trowbridge-Reitz) and Beckmann microfacet lobes with
//! height-correlated Smith masking, isotropic or anisotropic, and a fabric sheen
//! lobe (Estevez and Kulla 2017's "Charlie" distribution with Neubelt and
//! Pettineo's visibility) on top of any of them. The microfacet terms are
//! [`crate::model::microfacet`]'s (the exports are judged by the same ones). The Ward model of docs/model.md#ward-with-fresnel is
//! one of the choices too, through [`crate::model`] (its one implementation).
//!
//! Conventions as in the model: directions in the local frame (z the shading
//! normal), the BRDF `f(l, v)` in 1/sr without the cosine, Schlick's Fresnel on
//! `v . h`, the diffuse term `a_d / pi`. Only the simulator uses these truths.

pub use crate::model::microfacet::Microfacet;
use crate::model::microfacet::lobe;
use crate::model::ward::schlick;
use crate::model::{Vec3, WardParams};
use std::f32::consts::PI;

/// One ground-truth BRDF.
#[derive(Clone, Debug, PartialEq)]
pub enum TruthBrdf {
    /// The fitted model itself (docs/model.md#ward-with-fresnel).
    Ward(WardParams),
    /// A microfacet lobe: `a_d / pi + a_s D G F / (4 (n.l)(n.v))`.
    Microfacet {
        /// GGX or Beckmann.
        kind: Microfacet,
        /// Diffuse albedo.
        diffuse: [f32; 3],
        /// Specular albedo (scales the lobe).
        specular: [f32; 3],
        /// Fresnel F0 (Schlick).
        f0: f32,
        /// Roughness along x and y of the local frame (alpha = slope scale).
        alpha: (f32, f32),
    },
    /// A sheen lobe (fabric fibres: bright at grazing angles and back towards
    /// the light) added to a base BRDF.
    Sheen {
        /// The base BRDF.
        base: Box<TruthBrdf>,
        /// Sheen colour.
        colour: [f32; 3],
        /// Sheen roughness in (0, 1].
        roughness: f32,
    },
}

impl TruthBrdf {
    /// `f(l, v)` in 1/sr, RGB, no cosine; zero below the horizon.
    #[must_use]
    pub fn eval(&self, l: Vec3, v: Vec3) -> [f32; 3] {
        if l.z <= 0.0 || v.z <= 0.0 {
            return [0.0; 3];
        }
        match self {
            Self::Ward(p) => p.eval(l, v),
            Self::Microfacet {
                kind,
                diffuse,
                specular,
                f0,
                alpha,
            } => {
                let h = (l + v).normalize();
                let spec = lobe(*kind, *alpha, l, v) * schlick(*f0, v.dot(h).max(0.0));
                [0, 1, 2].map(|c| diffuse[c] / PI + specular[c] * spec)
            }
            Self::Sheen {
                base,
                colour,
                roughness,
            } => {
                let b = base.eval(l, v);
                let h = (l + v).normalize();
                let r = roughness.clamp(0.05, 1.0);
                let sin_h = (1.0 - h.z * h.z).max(0.0).sqrt();
                let d = (2.0 + 1.0 / r) * sin_h.powf(1.0 / r) / (2.0 * PI);
                let vis = 1.0 / (4.0 * (l.z + v.z - l.z * v.z));
                [0, 1, 2].map(|c| b[c] + colour[c] * d * vis)
            }
        }
    }

    /// The diffuse albedo (defined for every truth).
    #[must_use]
    pub fn diffuse(&self) -> [f32; 3] {
        match self {
            Self::Ward(p) => p.diffuse,
            Self::Microfacet { diffuse, .. } => *diffuse,
            Self::Sheen { base, .. } => base.diffuse(),
        }
    }

    /// The Ward parameters when the truth is the model itself.
    #[must_use]
    pub fn as_ward(&self) -> Option<&WardParams> {
        match self {
            Self::Ward(p) => Some(p),
            _ => None,
        }
    }

    /// The named truths of `simulate --brdf`.
    #[must_use]
    pub fn named(name: &str) -> Option<Self> {
        let ward = WardParams {
            diffuse: [0.55, 0.4, 0.3],
            specular: [0.5, 0.5, 0.5],
            f0: 0.05,
            sigma_x: 0.15,
            sigma_y: 0.15,
        };
        let ggx = |alpha| Self::Microfacet {
            kind: Microfacet::Ggx,
            diffuse: ward.diffuse,
            specular: [0.5; 3],
            f0: 0.05,
            alpha,
        };
        Some(match name {
            "ward" => Self::Ward(ward),
            "ggx" => ggx((0.15, 0.15)),
            "ggx-aniso" => ggx((0.08, 0.3)),
            "beckmann" => Self::Microfacet {
                kind: Microfacet::Beckmann,
                diffuse: ward.diffuse,
                specular: [0.5; 3],
                f0: 0.05,
                alpha: (0.15, 0.15),
            },
            "sheen" => Self::Sheen {
                base: Box::new(ggx((0.2, 0.2))),
                colour: [0.3, 0.25, 0.2],
                roughness: 0.4,
            },
            _ => return None,
        })
    }

    /// The names [`TruthBrdf::named`] knows.
    pub const NAMES: [&'static str; 5] = ["ward", "ggx", "ggx-aniso", "beckmann", "sheen"];
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(theta_deg: f32, phi_deg: f32) -> Vec3 {
        let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
        Vec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    }

    /// Integrates `f(l, v) cos(l)` over the hemisphere of `l` (midpoint rule).
    fn albedo(b: &TruthBrdf, v: Vec3) -> [f32; 3] {
        let (nt, np) = (256, 256);
        let mut sum = [0.0f64; 3];
        for i in 0..nt {
            let t = (i as f32 + 0.5) / nt as f32 * PI / 2.0;
            for j in 0..np {
                let p = (j as f32 + 0.5) / np as f32 * 2.0 * PI;
                let l = Vec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos());
                let f = b.eval(l, v);
                let w = f64::from(t.cos() * t.sin())
                    * f64::from(PI / 2.0 / nt as f32)
                    * f64::from(2.0 * PI / np as f32);
                for c in 0..3 {
                    sum[c] += f64::from(f[c]) * w;
                }
            }
        }
        sum.map(|x| x as f32)
    }

    #[test]
    fn truths_are_reciprocal_non_negative_and_conserve_energy() {
        for name in TruthBrdf::NAMES {
            let b = TruthBrdf::named(name).unwrap();
            for (a, c) in [((10.0, 0.0), (40.0, 120.0)), ((70.0, 30.0), (85.0, 200.0))] {
                let (l, v) = (dir(a.0, a.1), dir(c.0, c.1));
                let (x, y) = (b.eval(l, v), b.eval(v, l));
                for k in 0..3 {
                    assert!(x[k] >= 0.0 && x[k].is_finite(), "{name}");
                    assert!(
                        (x[k] - y[k]).abs() <= 1e-4 * x[k].max(1.0),
                        "{name}: {x:?} {y:?}"
                    );
                }
            }
            for theta in [0.0, 45.0, 80.0] {
                let a = albedo(&b, dir(theta, 10.0));
                assert!(
                    a.iter().all(|&x| x <= 1.0 + 1e-2),
                    "{name} at {theta}: {a:?}"
                );
            }
        }
    }

    #[test]
    fn ggx_golden_value() {
        // Normal incidence and reflection: h = n, D = 1 / (pi a^2), Lambda = 0,
        // G = 1, F = F0: f_s = a_s F0 / (4 pi a^2) + a_d / pi.
        let b = TruthBrdf::named("ggx").unwrap();
        let f = b.eval(Vec3::Z, Vec3::Z);
        let want = 0.5 * 0.05 / (4.0 * PI * 0.15 * 0.15) + 0.55 / PI;
        assert!((f[0] - want).abs() < 1e-5 * want, "{} vs {want}", f[0]);
    }
}
