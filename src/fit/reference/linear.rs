//! The linear solves: a_d and a_s for a fixed lobe by two-term non-negative
//! least squares, the sums they need (with an AVX2 twin), and the precomputed
//! observations the coarse and lobe searches evaluate candidates on.

#[allow(clippy::wildcard_imports)]
use super::*;

/// Solves `min sum w (a d_k + b s_k - m_k)^2` over the box `0 <= a <= 1`,
/// `0 <= b <= b_max` (the convex quadratic's minimum lies at the interior
/// solution or on an edge: every candidate is tried). Also returns the specular
/// basis energy `sum w s^2`, so callers can tell an unobserved lobe, and the
/// cost at the solution.
pub(super) fn two_term_nnls(
    rows: impl Iterator<Item = (f64, f64, f64, f64)>,
    b_max: f64,
) -> (f64, f64, f64, f64) {
    let mut sums = NnlsSums::default();
    for (d, s, m, w) in rows {
        sums.add_diffuse(d, m, w);
        sums.add_specular(d, s, m, w);
    }
    sums.solve(b_max)
}

/// The weighted sums [`two_term_nnls`] needs. The diffuse ones do not depend on
/// the lobe, so a search over many lobes adds them once and only the specular
/// ones per lobe, and only where the lobe is not zero.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct NnlsSums {
    pub(super) dd: f64,
    pub(super) ds: f64,
    pub(super) ss: f64,
    pub(super) dm: f64,
    pub(super) sm: f64,
    pub(super) mm: f64,
}

impl NnlsSums {
    #[inline]
    pub(super) fn add_diffuse(&mut self, d: f64, m: f64, w: f64) {
        self.dd += w * d * d;
        self.dm += w * d * m;
        self.mm += w * m * m;
    }

    #[inline]
    pub(super) fn add_specular(&mut self, d: f64, s: f64, m: f64, w: f64) {
        self.ds += w * d * s;
        self.ss += w * s * s;
        self.sm += w * s * m;
    }

    /// [`two_term_nnls`] from the sums.
    pub(super) fn solve(&self, b_max: f64) -> (f64, f64, f64, f64) {
        let NnlsSums {
            dd,
            ds,
            ss,
            dm,
            sm,
            mm,
        } = *self;
        // A bound that is NaN or negative (from a damaged model's lobe) would
        // make `clamp` panic: such a pixel gets no specular term instead.
        let b_max = if b_max.is_finite() && b_max > 0.0 {
            b_max
        } else {
            0.0
        };
        let det = dd * ss - ds * ds;
        let mut best = (0.0, 0.0);
        let mut best_cost = f64::INFINITY;
        let mut consider = |a: f64, b: f64| {
            if !a.is_finite() || !b.is_finite() {
                return;
            }
            let (a, b) = (a.clamp(0.0, 1.0), b.clamp(0.0, b_max));
            let c = a * a * dd + 2.0 * a * b * ds + b * b * ss - 2.0 * (a * dm + b * sm);
            if c < best_cost {
                best_cost = c;
                best = (a, b);
            }
        };
        if det > 1e-12 * dd.max(1e-30) * ss.max(1e-30) {
            consider((dm * ss - sm * ds) / det, (sm * dd - dm * ds) / det);
        }
        for a in [0.0, 1.0] {
            if ss > 0.0 {
                consider(a, (sm - a * ds) / ss);
            }
            consider(a, 0.0);
            consider(a, b_max);
        }
        if dd > 0.0 {
            consider(dm / dd, 0.0);
            consider((dm - b_max * ds) / dd, b_max);
        }
        (best.0, best.1, ss, (best_cost + mm).max(0.0))
    }
}

/// A pixel's observations prepared for the linear (a_d, a_s) solves of the
/// coarse search and the lobe search, as columns so that the lobe's sums
/// vectorise ([`linear_cost`]).
#[derive(Default)]
pub(super) struct Prepared {
    /// The lobe's geometry ([`LobeGeometry`]) in the frame it was prepared in;
    /// the coarse search prepares at alpha = 0, and turning the frame by alpha
    /// about the normal turns the half vector's slopes (u, v) by -alpha and
    /// leaves the rest as it is.
    pub(super) scale: Vec<f32>,
    pub(super) u: Vec<f32>,
    pub(super) v: Vec<f32>,
    /// Diffuse basis `(n . l) norm` (the specular one is `pi lobe` times it).
    pub(super) d: Vec<f64>,
    /// Weight over the squared noise scale, times d and times the measurement.
    pub(super) wd: Vec<f64>,
    pub(super) w: Vec<f64>,
    pub(super) wm: Vec<f64>,
}

impl Prepared {
    /// The slopes turned by `-angle` (the frame turned by `angle`) into `u`, `v`.
    pub(super) fn turned(&self, angle: f32, u: &mut Vec<f32>, v: &mut Vec<f32>) {
        let (sin, cos) = angle.sin_cos();
        u.clear();
        v.clear();
        u.extend(self.u.iter().zip(&self.v).map(|(&a, &b)| a * cos + b * sin));
        v.extend(self.u.iter().zip(&self.v).map(|(&a, &b)| b * cos - a * sin));
    }
}

/// Prepares `obs` in `frame` with Fresnel `f0`, and the diffuse sums of the
/// two-term NNLS (the same for every lobe).
pub(super) fn prepare_linear(obs: &[GreyObs], frame: &LocalFrame, f0: f32) -> (Prepared, NnlsSums) {
    let mut p = Prepared::default();
    let mut diffuse_sums = NnlsSums::default();
    for o in obs {
        let n_dot_l = frame.n.dot(o.l);
        let (ll, vl) = (frame.to_local(o.l), frame.to_local(o.v));
        let visible = n_dot_l > 0.0 && ll.z > 0.0 && vl.z > 0.0;
        let ns = noise_scale(o.value);
        let g = if visible {
            LobeGeometry::of(f0, ll, vl)
        } else {
            LobeGeometry::default()
        };
        let d = if visible {
            f64::from(n_dot_l * o.norm)
        } else {
            0.0
        };
        let (m, w) = (f64::from(o.value), f64::from(o.weight) / (ns * ns));
        diffuse_sums.add_diffuse(d, m, w);
        p.scale.push(g.scale);
        p.u.push(g.u);
        p.v.push(g.v);
        p.d.push(d);
        p.wd.push(w * d);
        p.w.push(w);
        p.wm.push(w * m);
    }
    (p, diffuse_sums)
}

/// The best grey a_d, a_s (a_s F0 <= 1) for a lobe of `widths` whose slopes
/// per observation are `u`, `v` (with `prepared`'s scales), and the cost there
/// (the sum of `grey_cost`).
pub(super) fn linear_cost(
    prepared: &Prepared,
    u: &[f32],
    v: &[f32],
    diffuse_sums: NnlsSums,
    widths: &LobeWidths,
    f0: f32,
) -> (f64, f64, f64) {
    crate::simd_dispatch!(
        linear_cost_avx2(prepared, u, v, diffuse_sums, widths, f0),
        linear_cost_body(prepared, u, v, diffuse_sums, widths, f0)
    )
}

/// [`linear_cost`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) fn linear_cost_avx2(
    prepared: &Prepared,
    u: &[f32],
    v: &[f32],
    diffuse_sums: NnlsSums,
    widths: &LobeWidths,
    f0: f32,
) -> (f64, f64, f64) {
    linear_cost_body(prepared, u, v, diffuse_sums, widths, f0)
}

// Inlined into the AVX2 twin so that it is compiled with those features.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(super) fn linear_cost_body(
    prepared: &Prepared,
    u: &[f32],
    v: &[f32],
    diffuse_sums: NnlsSums,
    widths: &LobeWidths,
    f0: f32,
) -> (f64, f64, f64) {
    // Eight lanes of sums, added up at the end: the loop has no branch and no
    // library call, so it vectorises.
    const LANES: usize = 8;
    let n = prepared.d.len().min(u.len()).min(v.len());
    let (mut ds, mut ss, mut sm) = ([0.0f64; LANES], [0.0f64; LANES], [0.0f64; LANES]);
    let p = prepared;
    // Whole chunks of LANES observations (fixed trip counts vectorise), then
    // the rest in the first lanes.
    let whole = n / LANES * LANES;
    for start in (0..whole).step_by(LANES) {
        lobe_sums::<LANES>(p, u, v, widths, start, LANES, [&mut ds, &mut ss, &mut sm]);
    }
    lobe_sums::<LANES>(
        p,
        u,
        v,
        widths,
        whole,
        n - whole,
        [&mut ds, &mut ss, &mut sm],
    );
    let mut sums = diffuse_sums;
    sums.ds += ds.iter().sum::<f64>();
    sums.ss += ss.iter().sum::<f64>();
    sums.sm += sm.iter().sum::<f64>();
    let (a, b, _, cost) = sums.solve(1.0 / f64::from(f0));
    (a, b, cost)
}

/// Adds observations `start..start + len` (`len <= L`) of the lobe's sums
/// (d s, s s, s m, weighted) to the lanes `sums`.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(super) fn lobe_sums<const L: usize>(
    p: &Prepared,
    u: &[f32],
    v: &[f32],
    widths: &LobeWidths,
    start: usize,
    len: usize,
    sums: [&mut [f64; L]; 3],
) {
    let [ds, ss, sm] = sums;
    let r = start..start + len;
    let (scale, u, v) = (&p.scale[r.clone()], &u[r.clone()], &v[r.clone()]);
    let (d, wd, w, wm) = (&p.d[r.clone()], &p.wd[r.clone()], &p.w[r.clone()], &p.wm[r]);
    let mut lobe = [0.0f32; L];
    for (((l, &sc), &u), &v) in lobe.iter_mut().zip(scale).zip(u).zip(v) {
        *l = lobe_from_columns(sc, u, v, widths);
    }
    for k in 0..len.min(L) {
        let s = f64::from(PI * lobe[k]) * d[k];
        ds[k] += wd[k] * s;
        ss[k] += w[k] * s * s;
        sm[k] += wm[k] * s;
    }
}
