//! Local shading frames from the heightmap, the shading normal and the anisotropy
//! angle (docs/model.md#frames).
//!
//! Sample frame: x along increasing image column, y along decreasing image row
//! (up), z out of the sample towards the top camera; mm and radians. The geometric
//! tangent is `t_g = normalize(dP/dx)` with `P = (x, y, H(x, y))`; the shading
//! normal `n_s` replaces the geometric normal; the tangent is re-orthogonalised
//! against `n_s` (Gram-Schmidt), `b = n_s x t`, and then `t` and `b` are rotated
//! around `n_s` by the anisotropy angle alpha.

use super::vec3::Vec3;

/// An orthonormal frame (t, b, n) expressed in the sample frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalFrame {
    /// Rotated tangent: the direction of `sigma_x`.
    pub t: Vec3,
    /// Rotated bitangent: the direction of `sigma_y`.
    pub b: Vec3,
    /// Shading normal.
    pub n: Vec3,
}

impl LocalFrame {
    /// Builds the frame from the geometric tangent, the shading normal (unit, z > 0)
    /// and the anisotropy angle in radians.
    #[inline]
    #[must_use]
    pub fn new(tangent_geometric: Vec3, n_s: Vec3, alpha: f32) -> Self {
        let mut t = tangent_geometric - n_s * tangent_geometric.dot(n_s);
        // Below this the projection is dominated by rounding and would not be
        // orthogonal to n after normalising.
        if t.dot(t) < 1e-6 {
            // The tangent is parallel to the normal (only for absurd slopes): fall
            // back to the sample's y axis so the frame stays defined.
            t = Vec3::new(0.0, 1.0, 0.0).cross(n_s);
        }
        let t = t.normalize();
        let b = n_s.cross(t);
        let (s, c) = alpha.sin_cos();
        Self {
            t: t * c + b * s,
            b: b * c - t * s,
            n: n_s,
        }
    }

    /// The derivative of [`LocalFrame::new`]'s `t`, `b` and `n` when the shading
    /// normal moves along `dn` (returned as a frame of derivative vectors; `dn`
    /// itself is its `n`). For fitters that differentiate through the frame.
    #[must_use]
    pub fn derivative(tangent_geometric: Vec3, n_s: Vec3, alpha: f32, dn: Vec3) -> Self {
        let along = tangent_geometric.dot(n_s);
        let mut w = tangent_geometric - n_s * along;
        let mut dw = (dn * along + n_s * tangent_geometric.dot(dn)) * -1.0;
        if w.dot(w) < 1e-6 {
            let y = Vec3::new(0.0, 1.0, 0.0);
            w = y.cross(n_s);
            dw = y.cross(dn);
        }
        let len = w.length();
        let t0 = w * (1.0 / len);
        let dt0 = (dw - t0 * t0.dot(dw)) * (1.0 / len);
        let db0 = dn.cross(t0) + n_s.cross(dt0);
        let (s, c) = alpha.sin_cos();
        Self {
            t: dt0 * c + db0 * s,
            b: db0 * c - dt0 * s,
            n: dn,
        }
    }

    /// The frame of a flat pixel: geometric tangent along x.
    #[inline]
    #[must_use]
    pub fn flat(n_s: Vec3, alpha: f32) -> Self {
        Self::new(Vec3::new(1.0, 0.0, 0.0), n_s, alpha)
    }

    /// Expresses a sample-frame direction in this local frame.
    #[inline]
    #[must_use]
    pub fn to_local(&self, d: Vec3) -> Vec3 {
        Vec3::new(d.dot(self.t), d.dot(self.b), d.dot(self.n))
    }
}

/// The geometric tangent of pixel (`col`, `row`) of a row-major heightmap in mm,
/// `dP/dx` with central differences (one-sided at the border).
#[must_use]
pub fn geometric_tangent(
    height_mm: &[f32],
    width: usize,
    col: usize,
    row: usize,
    pitch_x_mm: f32,
) -> Vec3 {
    let (h_x, _) = height_gradient(height_mm, width, col, row, pitch_x_mm, 1.0);
    Vec3::new(1.0, 0.0, h_x).normalize()
}

/// The geometric normal `normalize(-dH/dx, -dH/dy, 1)` of a pixel.
#[must_use]
pub fn geometric_normal(
    height_mm: &[f32],
    width: usize,
    col: usize,
    row: usize,
    pitch_x_mm: f32,
    pitch_y_mm: f32,
) -> Vec3 {
    let (h_x, h_y) = height_gradient(height_mm, width, col, row, pitch_x_mm, pitch_y_mm);
    Vec3::new(-h_x, -h_y, 1.0).normalize()
}

/// `(dH/dx, dH/dy)` in mm/mm at a pixel. y points up, i.e. towards lower rows.
#[must_use]
pub fn height_gradient(
    height_mm: &[f32],
    width: usize,
    col: usize,
    row: usize,
    pitch_x_mm: f32,
    pitch_y_mm: f32,
) -> (f32, f32) {
    let rows = height_mm.len() / width.max(1);
    let at = |c: usize, r: usize| height_mm[r * width + c];
    let (c0, c1) = (col.saturating_sub(1), (col + 1).min(width - 1));
    let (r0, r1) = (row.saturating_sub(1), (row + 1).min(rows - 1));
    let h_x = if c1 > c0 {
        (at(c1, row) - at(c0, row)) / ((c1 - c0) as f32 * pitch_x_mm)
    } else {
        0.0
    };
    // Row r0 is above row r1, so going up (+y) means going from r1 to r0.
    let h_y = if r1 > r0 {
        (at(col, r0) - at(col, r1)) / ((r1 - r0) as f32 * pitch_y_mm)
    } else {
        0.0
    };
    (h_x, h_y)
}

/// The unit normal from its stored x and y (docs/model.md#parameter-maps: z = sqrt(1 - x^2 - y^2)).
#[inline]
#[must_use]
pub fn normal_from_xy(x: f32, y: f32) -> Vec3 {
    let z2 = 1.0 - x * x - y * y;
    if z2 > 1e-8 {
        Vec3::new(x, y, z2.sqrt())
    } else {
        // On or beyond the horizon: project back to just above it.
        Vec3::new(x, y, 1e-4).normalize()
    }
}

/// Wraps an anisotropy angle into [-pi/2, pi/2): alpha and alpha + pi are the
/// same lobe (docs/model.md#ward-with-fresnel).
#[must_use]
pub fn wrap_alpha(a: f32) -> f32 {
    let w = (a + std::f32::consts::FRAC_PI_2).rem_euclid(std::f32::consts::PI)
        - std::f32::consts::FRAC_PI_2;
    if w >= std::f32::consts::FRAC_PI_2 {
        w - std::f32::consts::PI
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_derivative_matches_central_differences() {
        for (tg, n, alpha, dn) in [
            (
                Vec3::new(1.0, 0.0, 0.1),
                Vec3::new(0.1, -0.05, 1.0),
                0.4,
                Vec3::new(1.0, 0.0, -0.1),
            ),
            (
                Vec3::new(0.9, 0.1, -0.3),
                Vec3::new(-0.3, 0.2, 0.9),
                -1.2,
                Vec3::new(0.2, 0.7, 0.1),
            ),
        ] {
            let (tg, n) = (tg.normalize(), n.normalize());
            let d = LocalFrame::derivative(tg, n, alpha, dn);
            let h = 1e-3;
            let (plus, minus) = (
                LocalFrame::new(tg, (n + dn * h).normalize(), alpha),
                LocalFrame::new(tg, (n - dn * h).normalize(), alpha),
            );
            // The frame is built from a unit normal: differentiate along the
            // part of dn that keeps it unit.
            let dn_unit = dn - n * n.dot(dn);
            let du = LocalFrame::derivative(tg, n, alpha, dn_unit);
            for (got, p, m) in [
                (du.t, plus.t, minus.t),
                (du.b, plus.b, minus.b),
                (du.n, plus.n, minus.n),
            ] {
                let want = (p - m) * (1.0 / (2.0 * h));
                assert!((got - want).length() < 2e-3, "{got:?} vs {want:?}");
            }
            assert_eq!(d.n, dn);
        }
    }

    fn assert_orthonormal(f: &LocalFrame) {
        for (a, b) in [(f.t, f.b), (f.t, f.n), (f.b, f.n)] {
            assert!(a.dot(b).abs() < 1e-5, "not orthogonal: {f:?}");
        }
        for v in [f.t, f.b, f.n] {
            assert!((v.length() - 1.0).abs() < 1e-5, "not unit: {f:?}");
        }
        // Right-handed: t x b = n.
        let c = f.t.cross(f.b);
        assert!((c - f.n).length() < 1e-5, "not right-handed: {f:?}");
    }

    #[test]
    fn frame_is_orthonormal_for_tilted_normals_and_slopes() {
        for i in 0..20 {
            for j in 0..20 {
                let n =
                    Vec3::new((i as f32 - 10.0) * 0.09, (j as f32 - 10.0) * 0.07, 1.0).normalize();
                let tg = Vec3::new(1.0, 0.0, (i as f32 - 7.0) * 0.3).normalize();
                for k in 0..8 {
                    let alpha = -std::f32::consts::FRAC_PI_2 + k as f32 * 0.39;
                    assert_orthonormal(&LocalFrame::new(tg, n, alpha));
                }
            }
        }
    }

    #[test]
    fn frame_stays_orthonormal_when_the_tangent_nearly_equals_the_normal() {
        let t_g = Vec3::new(1.0, 0.0, 0.2).normalize();
        for eps in [0.0, 1e-7, 1e-5, 1e-4, 1e-3] {
            let n = Vec3::new(1.0, eps, 0.2).normalize();
            assert_orthonormal(&LocalFrame::new(t_g, n, 0.4));
        }
    }

    #[test]
    fn frame_rotates_with_alpha() {
        let f0 = LocalFrame::flat(Vec3::Z, 0.0);
        assert!((f0.t - Vec3::new(1.0, 0.0, 0.0)).length() < 1e-6);
        assert!((f0.b - Vec3::new(0.0, 1.0, 0.0)).length() < 1e-6);
        let a = 0.7_f32;
        let f = LocalFrame::flat(Vec3::Z, a);
        // The tangent turns counter-clockwise about z by alpha.
        assert!((f.t - Vec3::new(a.cos(), a.sin(), 0.0)).length() < 1e-6);
        assert!((f.b - Vec3::new(-a.sin(), a.cos(), 0.0)).length() < 1e-6);
        // A direction along the rotated tangent is local x.
        let d = f.to_local(Vec3::new(a.cos(), a.sin(), 0.0));
        assert!((d - Vec3::new(1.0, 0.0, 0.0)).length() < 1e-6);
        // alpha and alpha + pi describe the same lobe (sigma along +-t).
        let g = LocalFrame::flat(Vec3::Z, a + std::f32::consts::PI);
        assert!((g.t + f.t).length() < 1e-5);
    }

    #[test]
    fn heightmap_gradient_and_normal() {
        // H = 0.5 x - 0.25 y on a 5 x 4 grid with pitch 0.1 mm: columns increase x,
        // rows decrease y.
        let (w, h, p) = (5, 4, 0.1_f32);
        let mut height = vec![0.0; w * h];
        for r in 0..h {
            for c in 0..w {
                let x = c as f32 * p;
                let y = -(r as f32) * p;
                height[r * w + c] = 0.5 * x - 0.25 * y;
            }
        }
        let (hx, hy) = height_gradient(&height, w, 2, 1, p, p);
        assert!(
            (hx - 0.5).abs() < 1e-5 && (hy + 0.25).abs() < 1e-5,
            "{hx} {hy}"
        );
        let n = geometric_normal(&height, w, 2, 1, p, p);
        let want = Vec3::new(-0.5, 0.25, 1.0).normalize();
        assert!((n - want).length() < 1e-5);
        let t = geometric_tangent(&height, w, 0, 0, p);
        assert!((t - Vec3::new(1.0, 0.0, 0.5).normalize()).length() < 1e-5);
        assert!(t.dot(n).abs() < 1e-5);
    }

    #[test]
    fn normal_from_xy_is_unit_and_above_horizon() {
        for (x, y) in [(0.0, 0.0), (0.6, 0.0), (0.7, 0.7), (1.0, 0.5)] {
            let n = normal_from_xy(x, y);
            assert!((n.length() - 1.0).abs() < 1e-5 && n.z > 0.0);
        }
    }
}
