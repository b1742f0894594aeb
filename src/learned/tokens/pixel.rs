//! The per-pixel inputs beside the pooled tokens: the height slopes, a
//! Lambertian photometric-stereo estimate and the closed-form lobe estimate.

#[allow(clippy::wildcard_imports)]
use super::*;

/// Values of the Lambertian estimate among the per-pixel inputs.
pub const LAMBERT_FEATURES: usize = 5;
/// Values of the specular-lobe estimate among the per-pixel inputs
/// ([`lobe_estimate`]).
pub const LOBE_FEATURES: usize = 8;
/// All per-pixel inputs of [`pixel_inputs`].
pub const PIXEL_INPUTS: usize = 2 + LAMBERT_FEATURES + LOBE_FEATURES;

#[inline]
fn grey_of(t: &PixelToken) -> f32 {
    if t.colour {
        LUMINANCE_WEIGHTS[0] * t.target[0]
            + LUMINANCE_WEIGHTS[1] * t.target[1]
            + LUMINANCE_WEIGHTS[2] * t.target[2]
    } else {
        t.target[0]
    }
}

/// The per-pixel inputs the network gets beside the pooled tokens: the height
/// slopes dH/dx, dH/dy (unitless); a Lambertian photometric-stereo estimate from
/// the darker 60 % of the tokens (`m z.l = a_d n . l` solved for `a_d n` by
/// least squares on the grey values, colour from the ratio of the colour tokens'
/// channels to their luminance): RGB albedo and the normal's x and y; then the
/// specular lobe that the brighter tokens imply ([`lobe_estimate`], in the
/// frame of that normal and the geometric `tangent`). Pan tokens of a
/// colour-filtered LED are left out of both: their value is the filter's
/// weighted sum of RGB, not luminance (the colour token of the same capture
/// carries it). One definition for training (on the sampled tokens) and
/// inference (on all).
#[must_use]
pub fn pixel_inputs(slopes: [f32; 2], tangent: Vec3, tokens: &[PixelToken]) -> [f32; PIXEL_INPUTS] {
    // The selection runs on (grey, index) keys, not on the tokens (a token is
    // 100 bytes); per-thread buffer, this runs once per pixel.
    thread_local! {
        static KEYS: std::cell::RefCell<Vec<(f32, u32)>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    KEYS.with(|k| pixel_inputs_with(slopes, tangent, tokens, &mut k.borrow_mut()))
}

fn pixel_inputs_with(
    slopes: [f32; 2],
    tangent: Vec3,
    tokens: &[PixelToken],
    keys: &mut Vec<(f32, u32)>,
) -> [f32; PIXEL_INPUTS] {
    // Luminance tokens only (pan tokens of a colour-filtered LED are left out).
    keys.clear();
    keys.extend(
        tokens
            .iter()
            .enumerate()
            .filter(|(_, t)| t.colour || t.weights == LUMINANCE_WEIGHTS)
            .map(|(i, t)| (grey_of(t), i as u32)),
    );
    let n = keys.len();
    let keep = (n * 6 / 10).max(n.min(6));
    if keep > 0 && keep < n {
        keys.select_nth_unstable_by(keep, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }
    let token = |k: &(f32, u32)| &tokens[k.1 as usize];
    let kept = &keys[..keep];
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    let (mut rgb, mut lum) = ([0.0f64; 3], 0.0f64);
    for t in kept.iter().map(token) {
        let l = [f64::from(t.l.x), f64::from(t.l.y), f64::from(t.l.z)];
        let y = f64::from(grey_of(t)) * l[2].max(f64::from(crate::model::measurement::MIN_Z_DOT_L));
        for a in 0..3 {
            atb[a] += l[a] * y;
            for b in 0..3 {
                ata[a][b] += l[a] * l[b];
            }
        }
        if t.colour {
            for (acc, &x) in rgb.iter_mut().zip(&t.target) {
                *acc += f64::from(x);
            }
            lum += f64::from(grey_of(t));
        }
    }
    for (a, row) in ata.iter_mut().enumerate() {
        row[a] += 1e-6;
    }
    let (albedo, normal) = match solve3(ata, atb) {
        Some(b) if b[2] > 0.0 => {
            let len = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
            (
                len.min(2.0) as f32,
                Vec3::new(
                    (b[0] / len) as f32,
                    (b[1] / len) as f32,
                    (b[2] / len) as f32,
                ),
            )
        }
        _ => (0.0, Vec3::Z),
    };
    let chroma = |c: usize| {
        if lum > 1e-6 {
            (rgb[c] / lum) as f32
        } else {
            1.0
        }
    };
    let lobe = lobe_estimate_of(keys, |k| lobe_sample(token(k)), albedo, normal, tangent);
    let mut out = [0.0; PIXEL_INPUTS];
    out[..2 + LAMBERT_FEATURES].copy_from_slice(&[
        slopes[0],
        slopes[1],
        albedo * chroma(0),
        albedo * chroma(1),
        albedo * chroma(2),
        normal.x,
        normal.y,
    ]);
    out[2 + LAMBERT_FEATURES..].copy_from_slice(&lobe);
    out
}

/// What [`lobe_estimate`] returns where the tokens imply no lobe: a faint
/// (a_s F0 = 0.001), mid-width (sigma = 0.1) isotropic lobe, flagged not found.
pub const NO_LOBE: [f32; LOBE_FEATURES] = [
    -6.907_755,               // ln 0.001
    -std::f32::consts::LN_10, // ln 0.1
    -std::f32::consts::LN_10,
    1.0,
    0.0,
    0.0,
    0.0,
    0.0,
];

/// The closed-form estimate of the specular lobe of one pixel
/// ([`crate::fit::lobe::LobeQuadratic`]) from its tokens, given the grey diffuse
/// albedo `albedo` and the normal `n`.
///
/// Returns `[ln(a_s F0), ln sx, ln sy, cos 2 alpha, sin 2 alpha, p0, q0, found]`
/// with sx <= sy, inside docs/model.md#parameter-maps's ranges; [`NO_LOBE`] where fewer than eight
/// tokens carry a residual or the quadratic is not a lobe.
#[must_use]
pub fn lobe_estimate(
    tokens: &[PixelToken],
    albedo: f32,
    n: Vec3,
    tangent: Vec3,
) -> [f32; LOBE_FEATURES] {
    lobe_estimate_of(tokens, lobe_sample, albedo, n, tangent)
}

/// [`lobe_estimate`] over `items`, each read as a token's sample
/// ([`lobe_sample`]).
fn lobe_estimate_of<T>(
    items: &[T],
    sample: impl Fn(&T) -> (Vec3, Vec3, f32),
    albedo: f32,
    n: Vec3,
    tangent: Vec3,
) -> [f32; LOBE_FEATURES] {
    crate::fit::lobe::LobeQuadratic::fit(items, sample, albedo, n, tangent)
        .map_or(NO_LOBE, |q| q.features())
}

/// What the lobe estimate reads of a token: its directions and its grey value
/// times `z . l` (the measurement model's normalisation undone).
#[inline]
fn lobe_sample(t: &PixelToken) -> (Vec3, Vec3, f32) {
    (t.l, t.v, grey_of(t) * t.l.z.max(MIN_Z_DOT_L))
}

/// Solves a symmetric positive 3 x 3 system by Cramer's rule (None if singular).
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&a);
    if d.abs() < 1e-12 {
        return None;
    }
    let mut x = [0.0; 3];
    for (i, xi) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][i] = b[r];
        }
        *xi = det(&m) / d;
    }
    Some(x)
}
