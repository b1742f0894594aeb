//! How well a fit recovers known parameters on the pixels that no shadow or mask
//! touches (the accuracy goals of docs/fitting.md#accuracy-goals are measured there).

use super::observations::ObservationSource;
use crate::model::{SvbrdfMaps, Vec3};

/// Errors of a fit against the ground truth over clean pixels.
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
    source: &dyn ObservationSource,
    fit: &SvbrdfMaps,
    truth: &SvbrdfMaps,
) -> CleanAccuracy {
    let (w, h) = (source.width(), source.height());
    let mut a = CleanAccuracy {
        pixels: w * h,
        ..CleanAccuracy::default()
    };
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            if !source.clean(col, row) || !fit.is_valid(i) {
                continue;
            }
            a.clean_pixels += 1;
            let (x, y) = (
                Vec3::from_array(fit.normal[i]),
                Vec3::from_array(truth.normal[i]),
            );
            a.normal_deg += f64::from(x.dot(y).clamp(-1.0, 1.0)).acos().to_degrees();
            for c in 0..3 {
                a.diffuse_mae += f64::from((fit.diffuse[i][c] - truth.diffuse[i][c]).abs()) / 3.0;
            }
            for c in 0..2 {
                a.log_sigma_mae +=
                    f64::from((fit.sigma[i][c].ln() - truth.sigma[i][c].ln()).abs()) / 2.0;
            }
        }
    }
    let n = a.clean_pixels.max(1) as f64;
    a.normal_deg /= n;
    a.diffuse_mae /= n;
    a.log_sigma_mae /= n;
    a
}
