//! The material the exports carry (docs/model.md#the-gltf-material): glTF 2.0's
//! metallic-roughness BRDF with metallic 0 and the `KHR_materials_specular` and
//! `KHR_materials_anisotropy` extensions, as Khronos specifies it, so that a
//! conversion from Ward can be judged by what a renderer will show:
//!
//! ```text
//! F_c(l, v) = s f0_c + (s - s f0_c) (1 - v . h)^5      f0_c = min(0.04 k_c, 1)
//! f(l, v)   = (1 - max_c F_c) base_c / pi + F_c D(h) G2 / (4 (n . l)(n . v))
//! ```
//!
//! `s` the specular weight, `k` the specular colour, `D` and `G2` the
//! anisotropic GGX of [`super::microfacet`] with roughness `(alpha_t,
//! alpha_b)` along the anisotropy direction (the local frame's x) and across
//! it: glTF's `alpha_t = mix(r^2, 1, A^2)`, `alpha_b = r^2` for roughness `r`
//! and anisotropy strength `A`. Directions in the local frame, no cosine.

use super::microfacet::{Microfacet, lobe};
use super::vec3::Vec3;
use super::ward::schlick;
use std::f32::consts::PI;

/// glTF's F0 of a dielectric of index 1.5 (`((1.5 - 1) / (1.5 + 1))^2`).
pub const DIELECTRIC_F0: f32 = 0.04;

/// One pixel of the glTF material, in the BRDF's own terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PbrParams {
    /// Base colour (linear RGB, [0, 1]).
    pub base: [f32; 3],
    /// Specular weight `s` (`specular`, [0, 1]).
    pub specular: f32,
    /// The dielectric F0 per channel before the weight: `min(0.04 k_c, 1)`.
    pub f0: [f32; 3],
    /// GGX roughness along the anisotropy direction and across it (`alpha_t
    /// >= alpha_b`), in (0, 1].
    pub alpha: (f32, f32),
}

impl PbrParams {
    /// The glTF roughness `r` and anisotropy strength `A` of [`PbrParams::alpha`].
    #[must_use]
    pub fn roughness_anisotropy(&self) -> (f32, f32) {
        let (at, ab) = self.alpha;
        let r = ab.max(0.0).sqrt();
        let a = if ab >= 1.0 {
            0.0
        } else {
            ((at - ab) / (1.0 - ab)).clamp(0.0, 1.0).sqrt()
        };
        (r, a)
    }

    /// [`PbrParams::alpha`] from glTF's roughness and anisotropy strength.
    #[must_use]
    pub fn alpha_of(roughness: f32, anisotropy: f32) -> (f32, f32) {
        let ab = roughness * roughness;
        let m = anisotropy * anisotropy;
        (ab * (1.0 - m) + m, ab)
    }

    /// The Fresnel term `F_c` for `c = v . h`.
    #[inline]
    #[must_use]
    pub fn fresnel(&self, c: f32) -> [f32; 3] {
        // s f0 + (s - s f0) w is s times Schlick's form with F0 = f0.
        self.f0.map(|f| self.specular * schlick(f, c))
    }

    /// The BRDF `f(l, v)` in 1/sr (RGB, no cosine), zero below either horizon.
    #[inline]
    #[must_use]
    pub fn eval(&self, l: Vec3, v: Vec3) -> [f32; 3] {
        if l.z <= 0.0 || v.z <= 0.0 {
            return [0.0; 3];
        }
        let h = (l + v).normalize();
        let f = self.fresnel(v.dot(h).max(0.0));
        let keep = 1.0 - f[0].max(f[1]).max(f[2]);
        let spec = lobe(Microfacet::Ggx, self.alpha, l, v);
        [0, 1, 2].map(|c| keep * self.base[c] / PI + f[c] * spec)
    }

    /// The diffuse part's weight `(1 - max_c F_c) / pi` alone (the base
    /// colour's coefficient), and the specular part, for a linear solve of
    /// the base colour.
    #[inline]
    #[must_use]
    pub fn parts(&self, l: Vec3, v: Vec3) -> (f32, [f32; 3]) {
        if l.z <= 0.0 || v.z <= 0.0 {
            return (0.0, [0.0; 3]);
        }
        let h = (l + v).normalize();
        let f = self.fresnel(v.dot(h).max(0.0));
        let keep = 1.0 - f[0].max(f[1]).max(f[2]);
        let spec = lobe(Microfacet::Ggx, self.alpha, l, v);
        (keep / PI, f.map(|x| x * spec))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(theta_deg: f32, phi_deg: f32) -> Vec3 {
        let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
        Vec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    }

    fn khronos_d(at: f32, ab: f32, h: Vec3) -> f32 {
        // D_GGX_anisotropic of the KHR_materials_anisotropy sample code.
        let a2 = at * ab;
        let f = Vec3::new(ab * h.x, at * h.y, a2 * h.z);
        let w2 = a2 / f.dot(f);
        a2 * w2 * w2 / PI
    }

    fn khronos_v(at: f32, ab: f32, l: Vec3, v: Vec3) -> f32 {
        // V_GGX_anisotropic of the same.
        let ggxv = l.z * Vec3::new(at * v.x, ab * v.y, v.z).length();
        let ggxl = v.z * Vec3::new(at * l.x, ab * l.y, l.z).length();
        (0.5 / (ggxv + ggxl)).clamp(0.0, 1.0)
    }

    #[test]
    fn the_lobe_is_khronos_sample_code() {
        for &(at, ab) in &[(0.3, 0.3), (0.6, 0.1), (1.0, 0.05)] {
            for &(a, b) in &[((10.0, 0.0), (30.0, 180.0)), ((60.0, 45.0), (20.0, 250.0))] {
                let (l, v) = (dir(a.0, a.1), dir(b.0, b.1));
                let h = (l + v).normalize();
                let want = khronos_d(at, ab, h) * khronos_v(at, ab, l, v);
                let got = lobe(Microfacet::Ggx, (at, ab), l, v);
                assert!(
                    (got - want).abs() <= 1e-5 * want.max(1.0),
                    "{got} vs {want}"
                );
            }
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn the_specular_extension_golden_values() {
        // Normal incidence, normal reflection: F = s min(0.04 k, 1), the
        // diffuse keeps 1 - max F.
        let p = PbrParams {
            base: [0.5, 0.4, 0.3],
            specular: 0.8,
            f0: [0.04, 0.08, 0.02],
            alpha: (0.2, 0.2),
        };
        let f = p.eval(Vec3::Z, Vec3::Z);
        let d = 1.0 / (PI * 0.04);
        let spec = d / 4.0; // G2 = 1 at normal incidence
        for c in 0..3 {
            let fc = 0.8 * p.f0[c];
            let want = (1.0 - 0.8 * 0.08) * p.base[c] / PI + fc * spec;
            assert!((f[c] - want).abs() < 1e-5 * want, "{c}: {} vs {want}", f[c]);
        }
        let (k, s) = p.parts(Vec3::Z, Vec3::Z);
        for c in 0..3 {
            assert!((k * p.base[c] + s[c] - f[c]).abs() < 1e-6);
        }
    }

    #[test]
    fn roughness_and_anisotropy_round_trip() {
        for &(r, a) in &[(0.3, 0.0), (0.5, 0.7), (0.1, 1.0)] {
            let p = PbrParams {
                base: [0.0; 3],
                specular: 1.0,
                f0: [0.04; 3],
                alpha: PbrParams::alpha_of(r, a),
            };
            let (r2, a2) = p.roughness_anisotropy();
            assert!((r - r2).abs() < 1e-6 && (a - a2).abs() < 1e-6, "{r2} {a2}");
        }
    }
}
