//! docs/metrics.md#mad-and-rmse's metrics: MAD and RMSE between image stacks (measured and fits
//! re-rendered under the measured geometries), normalised by the reference fit's
//! largest diffuse albedo value, and per-map parameter errors.

pub mod perceptual;
pub mod region;
pub mod region_sources;
pub mod regions_file;

use crate::io::images::{MeasuredImage, observations};
use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::model::SvbrdfMaps;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Sums over the valid observations for one pair of stacks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairSums {
    /// Sum of |A - B|.
    pub abs: f64,
    /// Sum of (A - B)^2.
    pub sq: f64,
    /// Number of observations.
    pub count: u64,
}

impl PairSums {
    fn add(&mut self, d: f64) {
        self.abs += d.abs();
        self.sq += d * d;
        self.count += 1;
    }

    fn merge(mut self, o: Self) -> Self {
        self.abs += o.abs;
        self.sq += o.sq;
        self.count += o.count;
        self
    }

    /// MAD = mean |A - B| / N.
    #[must_use]
    pub fn mad(&self, normaliser: f64) -> f64 {
        self.abs / self.count.max(1) as f64 / normaliser
    }

    /// RMSE = sqrt(mean (A - B)^2) / N.
    #[must_use]
    pub fn rmse(&self, normaliser: f64) -> f64 {
        (self.sq / self.count.max(1) as f64).sqrt() / normaliser
    }
}

/// The three pairs of docs/metrics.md#mad-and-rmse for one material, as sums.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StackComparison {
    /// Valid observations (pixel x image where the measurement is not -1 and
    /// every fit compared is valid).
    pub observations: u64,
    /// measured vs reference.
    pub measured_reference: Option<PairSums>,
    /// measured vs learned.
    pub measured_learned: Option<PairSums>,
    /// learned vs reference.
    pub learned_reference: Option<PairSums>,
}

/// Compares the measurements of `material` with the re-renderings of the fits
/// over all point-lit observations (pan and every poly channel). Fits must have
/// the material's size. `progress(fraction)` returns false to cancel (then
/// `None` is returned).
#[must_use]
pub fn compare_stacks(
    material: &Material,
    reference: Option<&SvbrdfMaps>,
    learned: Option<&SvbrdfMaps>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<StackComparison> {
    compare_stacks_split(material, (reference, learned), [None, None], None, progress)
        .map(|s| s.all)
}

/// [`compare_stacks`] over all observations, and apart over those each fit was
/// fitted to and those it never saw.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SplitComparison {
    /// Every observation (what [`compare_stacks`] returns).
    pub all: StackComparison,
    /// The observations the fits of each pair were fitted to (for
    /// `learned_reference`: those both were fitted to).
    pub fitted: StackComparison,
    /// The observations the fits of each pair never saw (for
    /// `learned_reference`: those neither saw).
    pub held_out: StackComparison,
}

/// [`compare_stacks`], split by hold-out: `held[0]` and `held[1]` say per
/// observation ([`observations`] order) whether the reference and the learned
/// fit held it out (`None`: it saw them all). `within`, where given, keeps
/// only the pixels it marks (a region, docs/metrics.md#regions).
#[must_use]
pub fn compare_stacks_split(
    material: &Material,
    (reference, learned): (Option<&SvbrdfMaps>, Option<&SvbrdfMaps>),
    held: [Option<&[bool]>; 2],
    within: Option<&[bool]>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<SplitComparison> {
    compare_images(
        material,
        &observations(material),
        (reference, learned),
        (held, within),
        progress,
    )
}

/// [`compare_stacks`] over the material's linear-light-source images (which
/// no fit reads: a test of prediction every fit takes); `None` observations
/// where it has none loaded. `within` and `progress` as there.
#[must_use]
pub fn compare_lls(
    material: &Material,
    (reference, learned): (Option<&SvbrdfMaps>, Option<&SvbrdfMaps>),
    within: Option<&[bool]>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<StackComparison> {
    let lls = crate::io::images::lls_observations(material);
    compare_images(
        material,
        &lls,
        (reference, learned),
        ([None, None], within),
        progress,
    )
    .map(|s| s.all)
}

/// The hold-out flags of each fit, and the pixels kept (all where `None`).
type Selection<'a> = ([Option<&'a [bool]>; 2], Option<&'a [bool]>);

fn compare_images(
    material: &Material,
    obs: &[MeasuredImage],
    (reference, learned): (Option<&SvbrdfMaps>, Option<&SvbrdfMaps>),
    (held, within): Selection<'_>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Option<SplitComparison> {
    /// Sums per bucket (all, fitted, held out) and pair (mr, ml, lr), and the
    /// observation counts per bucket.
    #[derive(Clone, Copy, Default)]
    struct Acc {
        sums: [[PairSums; 3]; 3],
        count: [u64; 3],
    }
    impl Acc {
        fn merge(mut self, o: Self) -> Self {
            for b in 0..3 {
                self.count[b] += o.count[b];
                for p in 0..3 {
                    self.sums[b][p] = self.sums[b][p].merge(o.sums[b][p]);
                }
            }
            self
        }
    }
    let (w, h) = (material.width, material.height);
    // (Each pixel's surfaces are made where the pixel is compared: no
    // per-pixel copy of the fits, whatever the material's size.)
    let valid_fit = |i: usize| {
        within.is_none_or(|m| m.get(i) == Some(&true))
            && reference.is_none_or(|m| m.is_valid(i))
            && learned.is_none_or(|m| m.is_valid(i))
    };
    let held_by = |mask: Option<&[bool]>, j: usize| mask.is_some_and(|m| m.get(j) == Some(&true));
    // Per observation: (reference held it out, learned held it out).
    let flags: Vec<(bool, bool)> = (0..obs.len())
        .map(|j| (held_by(held[0], j), held_by(held[1], j)))
        .collect();
    let cancelled = std::sync::atomic::AtomicBool::new(false);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let rows: Vec<Acc> = (0..h)
        .into_par_iter()
        .map(|row| {
            let mut acc = Acc::default();
            if cancelled.load(std::sync::atomic::Ordering::Relaxed) {
                return acc;
            }
            for col in 0..w {
                let i = row * w + col;
                if !valid_fit(i) {
                    continue;
                }
                let p = material.xyz_mm[i];
                let (ref_s, learn_s) = (
                    reference.map(|m| m.surface(i)),
                    learned.map(|m| m.surface(i)),
                );
                for (
                    MeasuredImage {
                        stack,
                        index: k,
                        geometry: o,
                        ..
                    },
                    &(r_held, l_held),
                ) in obs.iter().zip(&flags)
                {
                    let m = stack.of(material).get(*k, col, row);
                    if !is_valid(m) {
                        continue;
                    }
                    let m = f64::from(m.to_f32());
                    let bucket = |held: bool| if held { 2 } else { 1 };
                    acc.count[0] += 1;
                    let r = ref_s.as_ref().map(|s| f64::from(o.predict(s, p)));
                    let l = learn_s.as_ref().map(|s| f64::from(o.predict(s, p)));
                    let seen_by_any = (r.is_some() && !r_held) || (l.is_some() && !l_held);
                    let held_by_any = (r.is_some() && r_held) || (l.is_some() && l_held);
                    if seen_by_any && !held_by_any {
                        acc.count[1] += 1;
                    }
                    if held_by_any && !seen_by_any {
                        acc.count[2] += 1;
                    }
                    if let Some(r) = r {
                        acc.sums[0][0].add(m - r);
                        acc.sums[bucket(r_held)][0].add(m - r);
                    }
                    if let Some(l) = l {
                        acc.sums[0][1].add(m - l);
                        acc.sums[bucket(l_held)][1].add(m - l);
                    }
                    if let (Some(r), Some(l)) = (r, l) {
                        acc.sums[0][2].add(l - r);
                        if r_held == l_held {
                            acc.sums[bucket(r_held)][2].add(l - r);
                        }
                    }
                }
            }
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if d.is_multiple_of(8) && !progress(d as f32 / h as f32) {
                cancelled.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            acc
        })
        .collect();
    if cancelled.load(std::sync::atomic::Ordering::Relaxed) {
        return None;
    }
    let acc = rows.into_iter().fold(Acc::default(), Acc::merge);
    let bucket = |b: usize| StackComparison {
        observations: acc.count[b],
        measured_reference: reference.map(|_| acc.sums[b][0]),
        measured_learned: learned.map(|_| acc.sums[b][1]),
        learned_reference: (reference.is_some() && learned.is_some()).then_some(acc.sums[b][2]),
    };
    Some(SplitComparison {
        all: bucket(0),
        fitted: bucket(1),
        held_out: bucket(2),
    })
}

/// Per-map parameter errors between two fits (docs/metrics.md#mad-and-rmse).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ParamErrors {
    /// MAE of the diffuse albedo, over pixels and RGB.
    pub diffuse_mae: f64,
    /// MAE of a_s * F0, over pixels and RGB.
    pub specular_mae: f64,
    /// MAE of ln sigma, over pixels and both sigmas.
    pub log_sigma_mae: f64,
    /// Mean angle between the shading normals in degrees.
    pub normal_deg: f64,
    /// Mean anisotropy angle error modulo pi, in degrees (in [0, 90]).
    pub anisotropy_deg: f64,
    /// Number of pixels compared (valid in both).
    pub pixels: u64,
}

/// Angle difference modulo pi, in [0, pi/2], radians.
#[must_use]
pub fn angle_diff_mod_pi(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(std::f32::consts::PI);
    d.min(std::f32::consts::PI - d)
}

/// Parameter errors of `a` against `b` (same size) over pixels valid in both.
#[must_use]
pub fn param_errors(a: &SvbrdfMaps, b: &SvbrdfMaps) -> Option<ParamErrors> {
    param_errors_where(a, b, None)
}

/// As [`param_errors`], over the pixels where `mask` (row-major, when given) is
/// true: e.g. only the shadowed pixels.
#[must_use]
pub fn param_errors_where(
    a: &SvbrdfMaps,
    b: &SvbrdfMaps,
    mask: Option<&[bool]>,
) -> Option<ParamErrors> {
    if a.width != b.width || a.height != b.height || mask.is_some_and(|m| m.len() != a.len()) {
        return None;
    }
    let mut e = ParamErrors::default();
    for i in 0..a.len() {
        if !a.is_valid(i) || !b.is_valid(i) || mask.is_some_and(|m| !m[i]) {
            continue;
        }
        e.pixels += 1;
        for c in 0..3 {
            e.diffuse_mae += f64::from((a.diffuse[i][c] - b.diffuse[i][c]).abs());
            e.specular_mae +=
                f64::from((a.specular[i][c] * a.f0[i] - b.specular[i][c] * b.f0[i]).abs());
        }
        for c in 0..2 {
            e.log_sigma_mae += f64::from((a.sigma[i][c].ln() - b.sigma[i][c].ln()).abs());
        }
        let (na, nb) = (
            crate::model::Vec3::from_array(a.normal[i]).normalize(),
            crate::model::Vec3::from_array(b.normal[i]).normalize(),
        );
        e.normal_deg += f64::from(na.dot(nb).clamp(-1.0, 1.0)).acos().to_degrees();
        e.anisotropy_deg += f64::from(angle_diff_mod_pi(a.alpha[i], b.alpha[i])).to_degrees();
    }
    let p = e.pixels.max(1) as f64;
    e.diffuse_mae /= 3.0 * p;
    e.specular_mae /= 3.0 * p;
    e.log_sigma_mae /= 2.0 * p;
    e.normal_deg /= p;
    e.anisotropy_deg /= p;
    Some(e)
}

/// Errors of a fit against the ground truth over the pixels no shadow or
/// mask touches (the accuracy goals of docs/fitting.md#accuracy-goals are
/// measured there): [`param_errors_where`] over the source's clean pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CleanAccuracy {
    /// Pixels counted.
    pub clean_pixels: usize,
    /// All pixels.
    pub pixels: usize,
    /// Mean angle between the normals in degrees.
    pub normal_deg: f64,
    /// MAE of the diffuse albedo over RGB.
    pub diffuse_mae: f64,
    /// MAE of ln sigma over both sigmas.
    pub log_sigma_mae: f64,
}

/// Compares `fit` with `truth` (same size as `source`) on the clean pixels.
#[must_use]
pub fn clean_accuracy(
    source: &dyn crate::fit::observations::ObservationSource,
    fit: &SvbrdfMaps,
    truth: &SvbrdfMaps,
) -> CleanAccuracy {
    let (w, h) = (source.width(), source.height());
    let clean: Vec<bool> = (0..w * h).map(|i| source.clean(i % w, i / w)).collect();
    let e = param_errors_where(fit, truth, Some(&clean)).unwrap_or_default();
    CleanAccuracy {
        clean_pixels: e.pixels as usize,
        pixels: w * h,
        normal_deg: e.normal_deg,
        diffuse_mae: e.diffuse_mae,
        log_sigma_mae: e.log_sigma_mae,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WardParams;

    #[test]
    fn pair_sums_give_mad_and_rmse() {
        let mut s = PairSums::default();
        for d in [1.0, -1.0, 3.0, -3.0] {
            s.add(d);
        }
        assert_eq!(s.mad(2.0), 1.0);
        assert!((s.rmse(1.0) - 5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn angle_difference_is_modulo_pi() {
        let pi = std::f32::consts::PI;
        assert!(angle_diff_mod_pi(1.5, -1.5) < 0.15);
        assert!((angle_diff_mod_pi(0.0, pi / 2.0) - pi / 2.0).abs() < 1e-6);
        assert!(angle_diff_mod_pi(0.3, 0.3 + pi) < 1e-5);
    }

    #[test]
    fn param_errors_known_values() {
        let p = WardParams {
            diffuse: [0.5; 3],
            specular: [1.0; 3],
            f0: 0.1,
            sigma_x: 0.2,
            sigma_y: 0.2,
        };
        let a = SvbrdfMaps::uniform(4, 4, 1.0, 1.0, &p);
        assert_eq!(
            param_errors(&a, &a).unwrap(),
            ParamErrors {
                pixels: 16,
                ..Default::default()
            }
        );
        let mut b = a.clone();
        for i in 0..16 {
            b.diffuse[i] = [0.6; 3];
            b.sigma[i] = [0.4, 0.2];
            b.normal[i] = [0.0, 30f32.to_radians().sin(), 30f32.to_radians().cos()];
            b.alpha[i] = 0.5;
        }
        let e = param_errors(&a, &b).unwrap();
        assert!((e.diffuse_mae - 0.1).abs() < 1e-6);
        assert!((e.log_sigma_mae - 2f64.ln() / 2.0).abs() < 1e-6);
        assert!((e.normal_deg - 30.0).abs() < 1e-3);
        assert!((e.anisotropy_deg - 0.5f64.to_degrees()).abs() < 1e-3);
        assert_eq!(e.specular_mae, 0.0);
    }
}

/// Zenith bands (degrees, of the true normal) of [`normal_errors`].
pub const ZENITH_BANDS: [(f32, f32); 5] = [
    (0.0, 30.0),
    (30.0, 60.0),
    (60.0, 75.0),
    (75.0, 85.0),
    (85.0, 90.0),
];

/// Angular errors of normals in one set of pixels.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AngleStats {
    /// Lower and upper bound of the band (true zenith, degrees); 0-90 for all.
    pub zenith_deg: (f32, f32),
    /// Pixels counted.
    pub pixels: usize,
    /// Mean angular error in degrees (None without pixels).
    pub mean_deg: Option<f64>,
    /// Median angular error in degrees.
    pub median_deg: Option<f64>,
}

/// The angular error between fitted and true normals over a mask, overall and by
/// the true normal's zenith ([`ZENITH_BANDS`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NormalErrors {
    /// Over every pixel of the mask where the fit is valid.
    pub all: AngleStats,
    /// By band.
    pub bands: Vec<AngleStats>,
    /// Mask pixels the fit marks invalid (not counted above).
    pub invalid: usize,
}

fn angle_stats(zenith_deg: (f32, f32), mut errors: Vec<f64>) -> AngleStats {
    errors.sort_by(f64::total_cmp);
    let n = errors.len();
    let median = match n {
        0 => None,
        _ if n % 2 == 1 => Some(errors[n / 2]),
        _ => Some(0.5 * (errors[n / 2 - 1] + errors[n / 2])),
    };
    AngleStats {
        zenith_deg,
        pixels: n,
        mean_deg: (n > 0).then(|| errors.iter().sum::<f64>() / n as f64),
        median_deg: median,
    }
}

/// Angular errors (degrees) of `fit` against `truth` (unit normals, row-major)
/// where `mask` holds and `valid` (the fit's validity, if any) is set.
#[must_use]
pub fn normal_errors(
    truth: &[[f32; 3]],
    fit: &[[f32; 3]],
    mask: &[bool],
    valid: Option<&[f32]>,
) -> NormalErrors {
    let mut all = Vec::new();
    let mut bands: Vec<Vec<f64>> = vec![Vec::new(); ZENITH_BANDS.len()];
    let mut invalid = 0;
    for i in 0..truth.len().min(fit.len()).min(mask.len()) {
        if !mask[i] {
            continue;
        }
        if valid.is_some_and(|v| v[i] <= 0.5) {
            invalid += 1;
            continue;
        }
        let t = crate::model::Vec3::from_array(truth[i]).normalize();
        let f = crate::model::Vec3::from_array(fit[i]).normalize();
        let err = f64::from(t.dot(f).clamp(-1.0, 1.0)).acos().to_degrees();
        let zenith = t.z.clamp(-1.0, 1.0).acos().to_degrees();
        all.push(err);
        if let Some(b) = ZENITH_BANDS
            .iter()
            .position(|&(lo, hi)| zenith >= lo && (zenith < hi || hi >= 90.0))
        {
            bands[b].push(err);
        }
    }
    NormalErrors {
        all: angle_stats((0.0, 90.0), all),
        bands: ZENITH_BANDS
            .iter()
            .zip(bands)
            .map(|(&z, e)| angle_stats(z, e))
            .collect(),
        invalid,
    }
}

#[cfg(test)]
mod normal_tests {
    use super::*;

    #[test]
    fn normal_errors_by_band_with_known_angles() {
        // Truth: zenith 10, 50 and 80 degrees; fits off by 1, 2 and 4 degrees
        // about the y axis (in the zenith direction), one pixel masked, one invalid.
        let at = |deg: f32| {
            let r = deg.to_radians();
            [r.sin(), 0.0, r.cos()]
        };
        let truth = [at(10.0), at(50.0), at(80.0), at(20.0), at(30.0)];
        let fit = [at(11.0), at(48.0), at(84.0), at(60.0), at(0.0)];
        let mask = [true, true, true, false, true];
        let valid = [1.0, 1.0, 1.0, 1.0, 0.0];
        let e = normal_errors(&truth, &fit, &mask, Some(&valid));
        assert_eq!(e.all.pixels, 3);
        assert_eq!(e.invalid, 1);
        assert!((e.all.mean_deg.unwrap() - 7.0 / 3.0).abs() < 1e-3);
        assert!((e.all.median_deg.unwrap() - 2.0).abs() < 1e-3);
        assert!((e.bands[0].mean_deg.unwrap() - 1.0).abs() < 1e-3);
        assert!((e.bands[1].mean_deg.unwrap() - 2.0).abs() < 1e-3);
        assert_eq!(e.bands[2].pixels, 0);
        assert!((e.bands[3].mean_deg.unwrap() - 4.0).abs() < 1e-3);
        assert_eq!(e.bands[4].mean_deg, None);
    }
}
