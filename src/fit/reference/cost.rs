//! What an observation costs a lobe: the squared and the robust cost over a
//! pixel's grey observations (a clipped sample's one-sided error, never
//! through the robust loss), and the value the colour solve aims a clipped
//! sample at (docs/fitting.md#clipped-samples).

use super::grey::{basis, noise_scale, observation_residual, one_sided};
use super::{GreyObs, Lobe};
use crate::model::Vec3;
use crate::model::frame::LocalFrame;

/// The grey stage's weighted squared cost (noise units) of `lobe` on `obs`.
#[must_use]
pub fn grey_cost(lobe: &Lobe, tangent: Vec3, obs: &[GreyObs]) -> f64 {
    weighted_cost(lobe, tangent, obs, |_, e| e * e)
}

/// The grey stage's weighted robust cost of `lobe` on `obs`: each
/// observation's residual in noise units squared as the Levenberg-Marquardt
/// takes it ([`observation_residual`]: the Cauchy loss `c^2 ln(1 + e^2 / c^2)`
/// of a measurement, `c` the loss's scale; a clipped sample's plain square). Two fits of one pixel are
/// compared by it: a shadowed or inter-reflected observation, which the
/// model cannot explain, weighs in the squared cost as much as all the others
/// together and there favours a wrong normal that spreads the error.
#[must_use]
pub fn robust_grey_cost(lobe: &Lobe, tangent: Vec3, obs: &[GreyObs], c: f64) -> f64 {
    weighted_cost(lobe, tangent, obs, |o, e| {
        observation_residual(o, e, c).powi(2)
    })
}

fn weighted_cost(
    lobe: &Lobe,
    tangent: Vec3,
    obs: &[GreyObs],
    rho: impl Fn(&GreyObs, f64) -> f64,
) -> f64 {
    let frame = LocalFrame::new(tangent, lobe.normal, lobe.alpha);
    obs.iter()
        .map(|o| {
            let (d, s) = basis(lobe, &frame, o.l, o.v, o.norm);
            let r = one_sided(
                o,
                (f64::from(lobe.a_d * d + lobe.a_s * s) - f64::from(o.value))
                    / noise_scale(o.value),
            );
            f64::from(o.weight) * rho(o, r)
        })
        .sum()
}

/// Where the solve takes a clipped sample in, the value it aims at: the
/// level plus this many times the sensor noise there, the mean reading of a
/// sample that clips when its truth lies at the level (the mean of a normal
/// cut at its centre, sqrt(2 / pi)). The albedos otherwise settle about the
/// level, half of the taken-in samples just below it: with the level itself
/// as the value, 87.3 % of the clipped samples of a sphere with GGX truth
/// were reached (100 % within 2 %), with this 96.4 %; on a weave with Ward
/// truth 95.8 -> 97.0 % (tests/suite/clipped.rs).
pub const CLIP_TAKE_IN_SIGMAS: f64 = 0.797_884_560_802_865_4;

/// The value the solve aims at for a sample read as `value`: for a clipped
/// one (at its level `value`) the mean reading of [`CLIP_TAKE_IN_SIGMAS`].
pub(super) fn solved_value(value: f32, clipped: bool) -> f64 {
    let v = f64::from(value);
    if clipped {
        v + CLIP_TAKE_IN_SIGMAS * noise_scale(value)
    } else {
        v
    }
}
