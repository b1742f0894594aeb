//! Microfacet terms (docs/model.md#microfacet-lobes): the Trowbridge-Reitz
//! (GGX) and Beckmann distributions, anisotropic, with Smith's Lambda for
//! height-correlated masking. The simulator's non-Ward truths and the glTF
//! material of the exports ([`super::pbr`]) use them; directions in the local
//! frame (z the shading normal), roughness `alpha` along x and y.

use super::vec3::Vec3;
use std::f32::consts::PI;

/// A microfacet distribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Microfacet {
    /// Trowbridge-Reitz (GGX).
    Ggx,
    /// Beckmann.
    Beckmann,
}

/// The distribution `D(h)` (area-normalised: the integral of `D (n . h)` over
/// the hemisphere is 1).
#[inline]
#[must_use]
pub fn distribution(kind: Microfacet, (ax, ay): (f32, f32), h: Vec3) -> f32 {
    if h.z <= 0.0 {
        return 0.0;
    }
    let (x, y, z) = (h.x / ax, h.y / ay, h.z);
    match kind {
        Microfacet::Ggx => {
            let t = x * x + y * y + z * z;
            1.0 / (PI * ax * ay * t * t)
        }
        Microfacet::Beckmann => {
            let z2 = z * z;
            (-(x * x + y * y) / z2).exp() / (PI * ax * ay * z2 * z2)
        }
    }
}

/// Smith's Lambda for direction `w`.
#[inline]
#[must_use]
pub fn lambda(kind: Microfacet, (ax, ay): (f32, f32), w: Vec3) -> f32 {
    let z2 = w.z * w.z;
    if z2 <= 0.0 {
        return f32::INFINITY;
    }
    let a2_tan2 = (ax * ax * w.x * w.x + ay * ay * w.y * w.y) / z2;
    match kind {
        Microfacet::Ggx => 0.5 * (-1.0 + (1.0 + a2_tan2).sqrt()),
        Microfacet::Beckmann => {
            if a2_tan2 <= 0.0 {
                return 0.0;
            }
            // Walter et al. 2007's rational approximation.
            let a = 1.0 / a2_tan2.sqrt();
            if a >= 1.6 {
                0.0
            } else {
                (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a)
            }
        }
    }
}

/// The specular lobe `D G2 / (4 (n . l)(n . v))` per unit Fresnel, with the
/// height-correlated `G2 = 1 / (1 + Lambda(l) + Lambda(v))`: glTF's
/// `V_GGX * D_GGX` for [`Microfacet::Ggx`]. Zero below either horizon.
#[inline]
#[must_use]
pub fn lobe(kind: Microfacet, alpha: (f32, f32), l: Vec3, v: Vec3) -> f32 {
    if l.z <= 0.0 || v.z <= 0.0 {
        return 0.0;
    }
    let h = (l + v).normalize();
    let d = distribution(kind, alpha, h);
    let g = 1.0 / (1.0 + lambda(kind, alpha, l) + lambda(kind, alpha, v));
    d * g / (4.0 * l.z * v.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distributions_are_normalised() {
        // The integral of D(h) (n . h) over the hemisphere is 1.
        for kind in [Microfacet::Ggx, Microfacet::Beckmann] {
            for alpha in [(0.2, 0.2), (0.1, 0.4), (0.5, 0.5)] {
                let (nt, np) = (800, 200);
                let mut s = 0.0f64;
                for i in 0..nt {
                    let t = (i as f64 + 0.5) / nt as f64 * std::f64::consts::FRAC_PI_2;
                    for j in 0..np {
                        let p = (j as f64 + 0.5) / np as f64 * 2.0 * std::f64::consts::PI;
                        let h = Vec3::new(
                            (t.sin() * p.cos()) as f32,
                            (t.sin() * p.sin()) as f32,
                            t.cos() as f32,
                        );
                        s += f64::from(distribution(kind, alpha, h))
                            * t.cos()
                            * t.sin()
                            * (std::f64::consts::FRAC_PI_2 / nt as f64)
                            * (2.0 * std::f64::consts::PI / np as f64);
                    }
                }
                assert!((s - 1.0).abs() < 0.01, "{kind:?} {alpha:?}: {s}");
            }
        }
    }
}
