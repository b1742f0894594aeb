//! A closed-form estimate of a pixel's specular lobe: given the diffuse albedo
//! and the normal, the part of each observation that the Lambertian term does
//! not explain, `r = y / (n . l) - a_d` (y = `pi f (n . l)`), is the Ward lobe
//! `a_s F0 (h.h) / (h_z^4 sx sy) exp(-(u^2 / sx^2 + v^2 / sy^2))` (Fresnel taken
//! as F0, right near the lobe's peak), so `ln(r h_z^4 / h.h)` is a quadratic in
//! the half vector's slopes (p, q) in the frame (t0, b0, n) of the normal and the
//! geometric tangent. A weighted least-squares fit of that quadratic (weights
//! r^2, which undo the logarithm's amplification of noise; observations above 5 %
//! of the brightest residual) gives the lobe's quadratic form `A = R(alpha)
//! diag(1/sx^2, 1/sy^2) R(alpha)^T` and its centre (the normal's error in
//! slopes). The learned fit feeds it to the network; the reference fit starts
//! LM from it beside its coarse grid (which cannot hold every orientation of a
//! narrow anisotropic lobe).

use crate::fit::lm::{MAX_PARAMS, cholesky_solve};
use crate::model::Vec3;
use crate::model::frame::LocalFrame;
use crate::model::ward::{SIGMA_MAX, SIGMA_MIN};

/// The fitted quadratic: `ln(r h_z^4 / h.h) = c0 + c1 p + c2 q + c3 p^2 + c4 p q
/// + c5 q^2`.
pub struct LobeQuadratic {
    c: [f64; 6],
}

impl LobeQuadratic {
    // Dense linear algebra on fixed-size arrays reads best with explicit indices.
    #[allow(clippy::needless_range_loop)]
    /// Fits the quadratic to `items`, each giving (direction to the light,
    /// direction to the camera, `pi f (n . l)`: the grey value with the
    /// measurement model's normalisation undone), given the grey diffuse albedo
    /// and the normal; `None` where fewer than eight observations carry a
    /// residual or the quadratic is not a lobe (not concave).
    pub fn fit<T>(
        items: &[T],
        sample: impl Fn(&T) -> (Vec3, Vec3, f32),
        albedo: f32,
        n: Vec3,
        tangent: Vec3,
    ) -> Option<Self> {
        let frame = LocalFrame::new(tangent, n, 0.0);
        // The residual alone first (cheap; `None` below the horizons of `n` or
        // too near them to trust `1 / n.l`); the half vector's slopes only for
        // the tokens above the floor.
        let residual = |t: &T| {
            let (l, v, y) = sample(t);
            let nl = n.dot(l);
            (nl >= 0.05 && n.dot(v) >= 0.05).then(|| (y / nl - albedo, l, v))
        };
        let r_max = items
            .iter()
            .filter_map(residual)
            .fold(0.0f32, |m, (r, _, _)| m.max(r));
        let floor = (0.05 * r_max).max(1e-3);
        let mut ata = [[0.0f64; 6]; 6];
        let mut atb = [0.0f64; 6];
        let mut used = 0usize;
        for t in items {
            let Some((r, l, v)) = residual(t) else {
                continue;
            };
            if r <= floor {
                continue;
            }
            let h = frame.to_local(l + v);
            if h.z <= 1e-3 {
                continue;
            }
            used += 1;
            // ln(r h_z^4 / h.h) against the slopes (p, q).
            let hz2 = h.z * h.z;
            let (p, qq) = (f64::from(h.x / h.z), f64::from(h.y / h.z));
            let z = f64::from((r * hz2 * hz2 / h.dot(h)).ln());
            let w = f64::from(r) * f64::from(r);
            let x = [1.0, p, qq, p * p, p * qq, qq * qq];
            for a in 0..6 {
                atb[a] += w * x[a] * z;
                for b in a..6 {
                    ata[a][b] += w * x[a] * x[b];
                }
            }
        }
        if used < 8 {
            return None;
        }
        for a in 0..6 {
            for b in 0..a {
                ata[a][b] = ata[b][a];
            }
        }
        let mut m = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
        let mut rhs = [0.0f64; MAX_PARAMS];
        for a in 0..6 {
            m[a][..6].copy_from_slice(&ata[a]);
            rhs[a] = atb[a];
        }
        let c = cholesky_solve(&m, &rhs, 6)?;
        let q = Self {
            c: std::array::from_fn(|i| c[i]),
        };
        let (a11, a12, a22) = q.form();
        (a11 > 0.0 && a22 > 0.0 && a11 * a22 - a12 * a12 > 0.0).then_some(q)
    }

    /// The quadratic form `A` (z = c0 + b.s - s^T A s): (A11, A12, A22).
    fn form(&self) -> (f64, f64, f64) {
        (-self.c[3], -0.5 * self.c[4], -self.c[5])
    }

    /// The lobe as `[ln(a_s F0), ln sx, ln sy, cos 2 alpha, sin 2 alpha, p0, q0,
    /// 1]` with sx <= sy, inside docs/model.md#parameter-maps's ranges (the network's features).
    #[must_use]
    pub fn features(&self) -> [f32; 8] {
        let (a11, a12, a22) = self.form();
        let det = a11 * a22 - a12 * a12;
        let mean = 0.5 * (a11 + a22);
        let spread = (0.25 * (a11 - a22) * (a11 - a22) + a12 * a12).sqrt();
        let (k1, k2) = (mean + spread, (mean - spread).max(1e-12));
        let two_alpha = (2.0 * a12).atan2(a11 - a22);
        let clamp_sigma =
            |k: f64| (1.0 / k.sqrt()).clamp(f64::from(SIGMA_MIN), f64::from(SIGMA_MAX));
        let (sx, sy) = (clamp_sigma(k1), clamp_sigma(k2));
        // Centre s* = A^-1 b / 2 and the peak's logarithm c0 + b.s* / 2.
        let (b1, b2) = (self.c[1], self.c[2]);
        let p0 = 0.5 * (a22 * b1 - a12 * b2) / det;
        let q0 = 0.5 * (a11 * b2 - a12 * b1) / det;
        let peak = self.c[0] + 0.5 * (b1 * p0 + b2 * q0);
        let spec = (peak.min(5.0).exp() * sx * sy).clamp(1e-4, 1.0);
        [
            spec.ln() as f32,
            sx.ln() as f32,
            sy.ln() as f32,
            two_alpha.cos() as f32,
            two_alpha.sin() as f32,
            p0.clamp(-1.0, 1.0) as f32,
            q0.clamp(-1.0, 1.0) as f32,
            1.0,
        ]
    }
}
