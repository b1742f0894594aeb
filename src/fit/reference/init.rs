//! The start: a Lambertian photometric-stereo normal that shadows and
//! highlights cannot fool.

#[allow(clippy::wildcard_imports)]
use super::*;

/// The normal from Lambertian photometric stereo that shadows and highlights
/// cannot fool: a first solve on the darker 60 % of the lit observations (above
/// 5 % of the upper quartile), then three solves on the darker 60 % of those the
/// current solution sees lit (`n . l > 0.05`: at a grazing normal the lights
/// behind it, whose zeros pull a plain solve towards the camera, drop out) and
/// does not predict 2.5 times brighter than measured (cast shadows drop out).
#[must_use]
pub fn lambertian_init(obs: &[GreyObs]) -> Vec3 {
    // Per-thread buffers: this runs once per pixel of every fit.
    thread_local! {
        static SCRATCH: std::cell::RefCell<InitScratch> =
            std::cell::RefCell::new(InitScratch::default());
    }
    SCRATCH.with(|s| lambertian_init_with(obs, &mut s.borrow_mut()))
}

/// The buffers of [`lambertian_init`]: each usable observation as its value
/// over its norm and its index, the observations of one solve, the values.
#[derive(Default)]
struct InitScratch {
    usable: Vec<(f32, u32)>,
    chosen: Vec<(f32, u32)>,
    values: Vec<f32>,
}

fn lambertian_init_with(obs: &[GreyObs], s: &mut InitScratch) -> Vec3 {
    let InitScratch {
        usable,
        chosen,
        values,
    } = s;
    usable.clear();
    usable.extend(
        obs.iter()
            .enumerate()
            // A clipped sample is only a lower bound (likely a highlight).
            .filter(|(_, o)| o.weight > 0.0 && !o.clipped)
            .map(|(k, o)| (o.value / o.norm, k as u32)),
    );
    if usable.is_empty() {
        return Vec3::Z;
    }
    // Shadowed observations hold noise about zero; the floor is a fraction of
    // the upper quartile (not of the brightest, which a narrow highlight can
    // make a hundred times the diffuse level).
    values.clear();
    values.extend(usable.iter().map(|u| u.0));
    let q = (values.len() * 3 / 4).min(values.len() - 1);
    values.select_nth_unstable_by(q, f32::total_cmp);
    let floor = 0.05 * values[q];
    chosen.clear();
    chosen.extend(usable.iter().copied().filter(|u| u.0 > floor));
    if chosen.len() < 3 {
        chosen.clone_from(usable);
    }
    let Some(mut b) = lambertian_solve_indexed(obs, chosen) else {
        return Vec3::Z;
    };
    for _ in 0..3 {
        // Seen lit by the current solution, and not much darker than it
        // predicts: a cast shadow (a neighbouring thread between the light and
        // the pixel) keeps only what inter-reflection brings.
        let n = b * (1.0 / b.length());
        chosen.clear();
        chosen.extend(usable.iter().copied().filter(|&(y, k)| {
            let l = obs[k as usize].l;
            n.dot(l) > 0.05 && y > floor && y >= 0.4 * b.dot(l)
        }));
        if chosen.len() < 3 {
            break;
        }
        match lambertian_solve_indexed(obs, chosen) {
            Some(m) => b = m,
            None => break,
        }
    }
    let n = b * (1.0 / b.length());
    if n.z < 0.05 {
        Vec3::new(n.x, n.y, 0.05).normalize()
    } else {
        n
    }
}

/// Least squares `b = a_d n` on the darker 60 % of the observations `chosen`
/// (value over norm and index into `obs`; reordered in place), so highlights
/// stay out; `b` itself (its length is the albedo).
fn lambertian_solve_indexed(obs: &[GreyObs], chosen: &mut [(f32, u32)]) -> Option<Vec3> {
    let keep = (chosen.len() * 6 / 10).max(chosen.len().min(6));
    if keep > 0 && keep < chosen.len() {
        chosen.select_nth_unstable_by(keep - 1, |a, b| a.0.total_cmp(&b.0));
    }
    lambertian_sums(chosen[..keep].iter().map(|&(y, k)| (&obs[k as usize], y)))
}

/// `b = a_d n` from the normal equations of `(observation, value / norm)`.
fn lambertian_sums<'o>(obs: impl Iterator<Item = (&'o GreyObs, f32)>) -> Option<Vec3> {
    let mut ata = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    let mut atb = [0.0f64; MAX_PARAMS];
    for (o, y) in obs {
        let l = [f64::from(o.l.x), f64::from(o.l.y), f64::from(o.l.z)];
        let y = f64::from(y);
        let w = f64::from(o.weight);
        for a in 0..3 {
            atb[a] += w * l[a] * y;
            for b in 0..3 {
                ata[a][b] += w * l[a] * l[b];
            }
        }
    }
    for (a, row) in ata.iter_mut().enumerate().take(3) {
        row[a] += 1e-9;
    }
    match lm::cholesky_solve(&ata, &atb, 3) {
        Some(b) if b[2] > 0.0 => Some(Vec3::new(b[0] as f32, b[1] as f32, b[2] as f32)),
        _ => None,
    }
}
