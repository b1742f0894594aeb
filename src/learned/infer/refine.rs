//! The refinement of the network's maps against the measurements: the
//! Lambertian restart, the lobe search, the LM polish on a subset and the
//! albedo solve.

#[allow(clippy::wildcard_imports)]
use super::*;

/// How the learned fit refines the network's maps against the measurements
/// ([`refine`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refinement {
    /// Search the lobe's size, aspect and angle around the network's
    /// ([`lobe_search`]) before the polish.
    ///
    /// [`lobe_search`]: crate::fit::reference::lobe_search
    pub search_lobe: bool,
    /// Levenberg-Marquardt iterations of the reference fit's grey stage from
    /// there ([`polish`]): the normal, F0 and lobe together; 0 keeps the
    /// network's normal and F0.
    ///
    /// [`polish`]: crate::fit::reference::polish
    pub polish_iterations: usize,
    /// The search and the polish see the brightest `keep_brightest` grey
    /// observations and one in `stride` of the rest, reweighted
    /// ([`PixelObs::subsample_into`]); the albedo solve sees all of them.
    ///
    /// [`PixelObs::subsample_into`]: crate::fit::observations::PixelObs::subsample_into
    pub keep_brightest: usize,
    /// See `keep_brightest`; 1 uses every observation.
    pub stride: usize,
}

impl Default for Refinement {
    /// The product's setting, measured on the test set of seed 11 (nine
    /// families, 128^2; median over materials of MAD(measured, learned) /
    /// MAD(measured, reference), then MAD(learned, reference) / MAD(measured,
    /// reference)): the network alone 6.53 / 6.05; albedos solved 4.01 / 3.60;
    /// lobe searched on all observations 2.70 / 2.11; then 3 LM iterations on
    /// all 1.44 / 0.54, 6 on all 1.18 / 0.23; 8 on the brightest 48 and one in
    /// 8 of the rest, each standing for its count ([`GreyObs::count`]; this)
    /// 1.11 / 0.22, one in 16 1.12 / 0.26. (Before the count, with the weights
    /// scaled inside the robust loss: one in 4 1.13 / 0.20, one in 8 1.13 /
    /// 0.25, one in 4 without the search 1.23 / 0.35.) Where the network's and
    /// the Lambertian normal disagree, comparing their searched lobes instead
    /// of their best coarse ones ([`searched_start`]): 1.074 / 0.194 -> 1.072
    /// / 0.194, the hardest material (onyx) 1.297 -> 1.261, in the same time;
    /// the GGX- and sheen-truth sets of that seed unchanged (1.034, 1.036).
    ///
    /// [`GreyObs::count`]: crate::fit::observations::GreyObs::count
    fn default() -> Self {
        Self {
            search_lobe: true,
            polish_iterations: 8,
            keep_brightest: 48,
            stride: 8,
        }
    }
}

impl Refinement {
    /// Only the albedos are solved: the network's lobe and normal are kept.
    pub const ALBEDOS_ONLY: Self = Self {
        search_lobe: false,
        polish_iterations: 0,
        keep_brightest: 0,
        stride: 1,
    };
}

/// Refines the network's maps of every valid pixel against the measurements:
/// optionally the lobe's size, aspect and angle searched around the network's,
/// then a few Levenberg-Marquardt iterations over the whole grey parameter set
/// (normal, F0, lobe), both on an importance-weighted subset of the
/// observations (see [`Refinement`]), and last the RGB diffuse and specular
/// albedos solved over every observation for that geometry (the reference
/// fit's colour stage: one linear least-squares solve in the box of docs/model.md#parameter-maps;
/// the albedos enter the model linearly, so for a given geometry they have one
/// best value, which the network's heads only approximate). What the steps
/// bring is measured in [`Refinement::default`]'s documentation.
/// `row_done()` is called once per row and returns false to cancel (then
/// `None` is returned); otherwise the polish's statistics.
pub fn refine(
    source: &dyn crate::fit::observations::ObservationSource,
    maps: &mut SvbrdfMaps,
    how: &Refinement,
    row_done: &(dyn Fn() -> bool + Sync),
) -> Option<crate::fit::reference::FitStats> {
    use crate::fit::lm::LmWorkspace;
    use crate::fit::observations::PixelObs;
    use crate::fit::reference::{FitStats, Lobe, colour_stage_with_sd, polish};
    let w = maps.width;
    let stop = std::sync::atomic::AtomicBool::new(false);
    let SvbrdfMaps {
        diffuse,
        specular,
        f0,
        sigma,
        alpha,
        normal,
        validity,
        uncertainty,
        colour_uncertainty,
        ..
    } = maps;
    // Where the polish runs, each pixel's error bars from it; elsewhere none.
    let n_px = diffuse.len();
    let mut sd =
        (how.polish_iterations > 0).then(|| vec![crate::model::maps::ParamSigma::CAP; n_px]);
    // Every pixel's albedos are solved: their error bars with them.
    let mut colour_sd = vec![[1.0f32; 6]; n_px];
    let validity = &*validity;
    let lum = |x: [f32; 3]| {
        crate::model::measurement::LUMINANCE_WEIGHTS
            .iter()
            .zip(x)
            .map(|(a, b)| a * b)
            .sum::<f32>()
    };
    let changes_geometry = how.search_lobe || how.polish_iterations > 0;
    let stats = diffuse
        .par_chunks_mut(w)
        .zip(specular.par_chunks_mut(w))
        .zip(f0.par_chunks_mut(w))
        .zip(sigma.par_chunks_mut(w))
        .zip(alpha.par_chunks_mut(w))
        .zip(normal.par_chunks_mut(w))
        .zip(sd_rows(sd.as_deref_mut(), w))
        .zip(colour_sd.par_chunks_mut(w.max(1)))
        .enumerate()
        .map_init(
            || {
                (
                    PixelObs::default(),
                    PixelObs::default(),
                    LmWorkspace::default(),
                )
            },
            |(px, sub, ws),
             (
                row,
                (((((((d_row, s_row), f0_row), sigma_row), alpha_row), n_row), mut sd_row), cu_row),
            )| {
                let mut stats = FitStats::default();
                if stop.load(std::sync::atomic::Ordering::Relaxed) {
                    return stats;
                }
                for col in 0..w {
                    let i = row * w + col;
                    if validity.as_ref().is_some_and(|v| v[i] < 0.5) {
                        continue;
                    }
                    let t = std::time::Instant::now();
                    source.gather(col, row, px);
                    px.grey.retain(|o| o.weight > 0.0);
                    stats.gather_seconds += t.elapsed().as_secs_f64();
                    let t = std::time::Instant::now();
                    let mut lobe = Lobe {
                        a_d: lum(d_row[col]),
                        a_s: lum(s_row[col]),
                        f0: f0_row[col],
                        sigma_x: sigma_row[col][0],
                        sigma_y: sigma_row[col][1],
                        alpha: alpha_row[col],
                        normal: crate::model::Vec3::from_array(n_row[col]).normalize(),
                    };
                    // A different subset per pixel, so that no image's
                    // absence shows as a pattern across the map.
                    if changes_geometry {
                        let phase = ((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f32
                            / (1u64 << 24) as f32;
                        px.subsample_into(how.keep_brightest, how.stride, phase, sub);
                    }
                    stats.init_seconds += t.elapsed().as_secs_f64();
                    if changes_geometry {
                        lobe = searched_start(px, sub, lobe, how, &mut stats);
                        // Only the polish moves F0 and the normal (written back
                        // only then, so that the search alone keeps them bit
                        // for bit).
                        if how.polish_iterations > 0 {
                            lobe = polish(sub, &lobe, how.polish_iterations, ws, &mut stats);
                            let fallback = fall_back(px, &lobe, ws, &mut stats);
                            if let Some(f) = &fallback {
                                lobe = f.lobe;
                            }
                            f0_row[col] = lobe.f0;
                            n_row[col] = lobe.normal.to_array();
                            if let Some(r) = sd_row.as_deref_mut() {
                                let t = std::time::Instant::now();
                                r[col] = fallback.map_or_else(
                                    || crate::fit::reference::polish_uncertainty(sub, &lobe),
                                    |f| f.sigma,
                                );
                                stats.uncertainty_seconds += t.elapsed().as_secs_f64();
                            }
                        }
                        sigma_row[col] = [lobe.sigma_x, lobe.sigma_y];
                        alpha_row[col] = lobe.alpha;
                    }
                    let t = std::time::Instant::now();
                    let (d, s, mut c) = colour_stage_with_sd(&lobe, px);
                    if let Some(r) = sd_row.as_deref() {
                        crate::fit::reference::with_lobe_sigma(&mut c, &r[col], &lobe, s);
                    }
                    d_row[col] = d;
                    s_row[col] = s;
                    cu_row[col] = c;
                    stats.colour_seconds += t.elapsed().as_secs_f64();
                }
                if !row_done() {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                }
                stats
            },
        )
        .reduce(FitStats::default, |a, b| a.merge(&b));
    if sd.is_some() {
        *uncertainty = sd;
    }
    *colour_uncertainty = Some(colour_sd);
    (!stop.load(std::sync::atomic::Ordering::Relaxed)).then_some(stats)
}

/// The mean squared residual (noise units) above which a polished pixel is
/// left unexplained and gets the reference fit's full search
/// ([`fall_back`]). At the noise the mean is about 1; a lobe the polish could
/// not reach (a steep flank the network has seen little of, a normal a cast
/// shadow pulled away) leaves it far above.
pub const FALLBACK_COST: f64 = 4.0;

/// Where the polished `lobe` leaves `px` unexplained ([`FALLBACK_COST`]), the
/// reference fit of the pixel from its own starts, if it explains all of the
/// pixel's observations better by the robust cost both minimise
/// ([`robust_costs`]: at the Cauchy scale the reference fit gives the better
/// one); counted in `reference_fallback`. By the squared cost a polished
/// normal tens of degrees off won on a thread's shadowed flank: it spreads
/// the error of the observations no normal explains (a cast shadow, light
/// from the next thread) over all of them, where the true normal explains
/// the rest to the noise (ridges at 30-60 deg: OURS 1.05 deg against REF
/// 0.15 deg).
///
/// [`robust_costs`]: crate::fit::reference::robust_costs
fn fall_back(
    px: &crate::fit::observations::PixelObs,
    lobe: &crate::fit::reference::Lobe,
    ws: &mut crate::fit::lm::LmWorkspace,
    stats: &mut crate::fit::reference::FitStats,
) -> Option<crate::fit::reference::PixelFit> {
    use crate::fit::reference::{ReferenceSettings, fit_pixel, mean_grey_cost, robust_costs};
    if mean_grey_cost(lobe, px) <= FALLBACK_COST {
        return None;
    }
    let settings = ReferenceSettings::default();
    let mut own = crate::fit::reference::FitStats::default();
    let fit = fit_pixel(px, None, &settings, ws, &mut own);
    stats.lm_seconds += own.init_seconds + own.lm_seconds;
    stats.iterations += own.iterations;
    stats.lm_evaluations += own.lm_evaluations;
    let [own_cost, polished] = robust_costs([&fit.lobe, lobe], px, &settings);
    (fit.valid && !fit.constrained && own_cost < polished).then(|| {
        stats.reference_fallback += 1;
        fit
    })
}

/// The rows of an optional uncertainty map, as a parallel iterator of
/// `Option<&mut [ParamSigma]>` to zip beside the maps' rows.
fn sd_rows(
    sd: Option<&mut [crate::model::maps::ParamSigma]>,
    w: usize,
) -> impl rayon::iter::IndexedParallelIterator<Item = Option<&mut [crate::model::maps::ParamSigma]>>
{
    match sd {
        Some(s) => rayon::iter::Either::Left(s.par_chunks_mut(w.max(1)).map(Some)),
        None => rayon::iter::Either::Right(rayon::iter::repeat_n((), usize::MAX).map(|()| None)),
    }
}

/// The start of the polish: the lobe searched around the network's
/// ([`lobe_search`], when `how.search_lobe`), from the network's normal or,
/// where the shadow-robust Lambertian normal disagrees with it by more than 2
/// degrees and explains the pixel better, from that one: the network has seen
/// few steep normals (a sphere's rim, a thread's flank). Both compare on the
/// subset `sub` (its weights make its cost estimate the full one): each
/// normal's searched lobe with linear albedos, or, without the search, each
/// normal's best coarse lobe. Records the check's time as `init_seconds`, the
/// searches' as `search_seconds`.
///
/// [`lobe_search`]: crate::fit::reference::lobe_search
fn searched_start(
    px: &crate::fit::observations::PixelObs,
    sub: &crate::fit::observations::PixelObs,
    lobe: crate::fit::reference::Lobe,
    how: &Refinement,
    stats: &mut crate::fit::reference::FitStats,
) -> crate::fit::reference::Lobe {
    use crate::fit::reference::{Lobe, best_coarse_cost, lambertian_init, lobe_search};
    let t = std::time::Instant::now();
    let restart = if how.polish_iterations > 0 {
        Some(lambertian_init(&px.grey)).filter(|n| n.dot(lobe.normal) < 2f32.to_radians().cos())
    } else {
        None
    }
    .map(|normal| Lobe { normal, ..lobe });
    stats.restart_checks += u64::from(restart.is_some());
    if !how.search_lobe {
        let better = restart.filter(|r| {
            best_coarse_cost(&sub.grey, px.tangent, r.normal)
                < best_coarse_cost(&sub.grey, px.tangent, lobe.normal)
        });
        stats.lambertian_start += u64::from(better.is_some());
        stats.init_seconds += t.elapsed().as_secs_f64();
        return better.unwrap_or(lobe);
    }
    stats.init_seconds += t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    // As the reference fit's starts: on the measured values, the clipped
    // samples (lower bounds) left to the polish.
    let measured = sub.unclipped_grey();
    let kept = lobe_search(&measured, sub.tangent, &lobe);
    let best = match restart.map(|r| lobe_search(&measured, sub.tangent, &r)) {
        Some(other) if other.0 < kept.0 => {
            stats.lambertian_start += 1;
            other.1
        }
        _ => kept.1,
    };
    stats.search_seconds += t.elapsed().as_secs_f64();
    best
}
