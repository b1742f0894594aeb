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
    let usable: Vec<&GreyObs> = obs.iter().filter(|o| o.weight > 0.0).collect();
    if usable.is_empty() {
        return Vec3::Z;
    }
    // Shadowed observations hold noise about zero; the floor is a fraction of
    // the upper quartile (not of the brightest, which a narrow highlight can
    // make a hundred times the diffuse level).
    let mut values: Vec<f32> = usable.iter().map(|o| o.value / o.norm).collect();
    let q = (values.len() * 3 / 4).min(values.len() - 1);
    values.select_nth_unstable_by(q, f32::total_cmp);
    let floor = 0.05 * values[q];
    let lit: Vec<&GreyObs> = usable
        .iter()
        .copied()
        .filter(|o| o.value / o.norm > floor)
        .collect();
    let first = if lit.len() >= 3 { &lit } else { &usable };
    let Some(mut b) = lambertian_solve(first) else {
        return Vec3::Z;
    };
    for _ in 0..3 {
        // Seen lit by the current solution, and not much darker than it
        // predicts: a cast shadow (a neighbouring thread between the light and
        // the pixel) keeps only what inter-reflection brings.
        let n = b * (1.0 / b.length());
        let seen: Vec<&GreyObs> = usable
            .iter()
            .copied()
            .filter(|o| {
                let y = o.value / o.norm;
                n.dot(o.l) > 0.05 && y > floor && y >= 0.4 * b.dot(o.l)
            })
            .collect();
        if seen.len() < 3 {
            break;
        }
        match lambertian_solve(&seen) {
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

/// Least squares `b = a_d n` on the darker 60 % of `obs` (highlights out);
/// `b` itself (its length is the albedo).
pub(super) fn lambertian_solve(obs: &[&GreyObs]) -> Option<Vec3> {
    let mut usable: Vec<&GreyObs> = obs.to_vec();
    let keep = (usable.len() * 6 / 10).max(usable.len().min(6));
    if keep > 0 && keep < usable.len() {
        usable.select_nth_unstable_by(keep - 1, |a, b| {
            (a.value / a.norm).total_cmp(&(b.value / b.norm))
        });
    }
    let mut ata = [[0.0f64; MAX_PARAMS]; MAX_PARAMS];
    let mut atb = [0.0f64; MAX_PARAMS];
    for o in &usable[..keep] {
        let l = [f64::from(o.l.x), f64::from(o.l.y), f64::from(o.l.z)];
        let y = f64::from(o.value / o.norm);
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
