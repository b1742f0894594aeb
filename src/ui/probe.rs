//! The pixel probe: one pixel's measured values over every point-lit
//! observation beside what each fit predicts for them (the measurement model of
//! docs/model.md#measurement-model), in observation order or sorted by half-angle.

use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::model::SvbrdfMaps;
use crate::rerender::{MeasuredImage, Stack, all_images};
use half::f16;
use std::sync::Arc;

/// A probed pixel's series.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeData {
    /// The pixel (column, row).
    pub pixel: (usize, usize),
    /// Observation names, in observation order.
    pub names: Vec<String>,
    /// Measured value per observation, `None` where it is masked.
    pub measured: Vec<Option<f32>>,
    /// Angle between the half vector and the sample's z axis, degrees.
    pub half_angle_deg: Vec<f32>,
    /// Per fit (panel title): its prediction per observation, `None` where the
    /// fit is invalid at this pixel.
    pub predictions: Vec<(String, Option<Vec<f32>>)>,
    /// Per fit valid here: its parameters at this pixel, with their standard
    /// deviations where the fit has them ([`parameter_line`]).
    pub parameters: Vec<(String, String)>,
}

/// A fit's parameters at pixel `i` in words, each with +- its standard
/// deviation where the fit carries an uncertainty (docs/fitting.md#uncertainty).
#[must_use]
pub fn parameter_line(maps: &SvbrdfMaps, i: usize) -> String {
    let lum = |c: [f32; 3]| {
        let w = crate::model::measurement::LUMINANCE_WEIGHTS;
        c[0] * w[0] + c[1] * w[1] + c[2] * w[2]
    };
    let s = maps.uncertainty.as_ref().map(|u| u[i]);
    let pm =
        |v: Option<f32>, digits: usize| v.map_or_else(String::new, |v| format!(" ± {v:.digits$}"));
    let n = maps.normal[i];
    let zenith = n[2].clamp(-1.0, 1.0).acos().to_degrees();
    format!(
        "a_d {:.3}{}, a_s×F0 {:.3}{}, F0 {:.3}{}, ln σx {:.2}{}, ln σy {:.2}{}, α {:.1}°{}, normal zenith {:.1}°{}",
        lum(maps.diffuse[i]),
        pm(s.map(|s| s.diffuse), 3),
        lum(maps.specular[i]) * maps.f0[i],
        pm(s.map(|s| s.specular), 3),
        maps.f0[i],
        pm(s.map(|s| s.f0), 3),
        maps.sigma[i][0].ln(),
        pm(s.map(|s| s.ln_sigma_x), 2),
        maps.sigma[i][1].ln(),
        pm(s.map(|s| s.ln_sigma_y), 2),
        maps.alpha[i].to_degrees(),
        pm(s.map(|s| s.alpha_deg), 1),
        zenith,
        pm(s.map(|s| s.normal_deg), 1),
    )
}

impl ProbeData {
    /// Observation indices in plotting order: as measured, or by half-angle.
    #[must_use]
    pub fn order(&self, by_half_angle: bool) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..self.names.len()).collect();
        if by_half_angle {
            idx.sort_by(|&a, &b| self.half_angle_deg[a].total_cmp(&self.half_angle_deg[b]));
        }
        idx
    }

    /// Mean absolute difference between a fit's predictions and the valid
    /// measurements, with the number of valid observations.
    #[must_use]
    pub fn mad(&self, fit: usize) -> Option<(f32, usize)> {
        let p = self.predictions.get(fit)?.1.as_ref()?;
        let (mut s, mut n) = (0.0f64, 0usize);
        for (m, q) in self.measured.iter().zip(p) {
            if let Some(m) = m {
                s += f64::from((m - q).abs());
                n += 1;
            }
        }
        (n > 0).then(|| ((s / n as f64) as f32, n))
    }
}

/// Probes pixel (`col`, `row`) of `m` with the given fits (title, maps).
#[must_use]
pub fn probe(
    m: &Material,
    fits: &[(String, Arc<SvbrdfMaps>)],
    col: usize,
    row: usize,
) -> Option<ProbeData> {
    if col >= m.width || row >= m.height {
        return None;
    }
    let i = row * m.width + col;
    let mut pan = vec![f16::ZERO; m.pan.images()];
    let mut poly = vec![f16::ZERO; m.poly.images()];
    m.pan.pixel_into(col, row, &mut pan);
    m.poly.pixel_into(col, row, &mut poly);
    let obs = all_images(m);
    let p = m.xyz_mm[i];
    let mut names = Vec::with_capacity(obs.len());
    let mut measured = Vec::with_capacity(obs.len());
    let mut half = Vec::with_capacity(obs.len());
    for MeasuredImage {
        stack,
        index: k,
        geometry: o,
        name,
    } in &obs
    {
        let v = match stack {
            Stack::Pan => pan[*k],
            Stack::Poly => poly[*k],
            Stack::Lls => m.lls.get(*k, col, row),
        };
        names.push(name.to_string());
        measured.push(is_valid(v).then(|| v.to_f32()));
        let l = (o.led_mm - p).normalize();
        let v = (o.camera_mm - p).normalize();
        let h = (l + v).normalize();
        half.push(h.z.clamp(-1.0, 1.0).acos().to_degrees());
    }
    let predictions = fits
        .iter()
        .map(|(title, maps)| {
            let series = maps.is_valid(i).then(|| {
                let s = maps.surface(i);
                obs.iter().map(|o| o.geometry.predict(&s, p)).collect()
            });
            (title.clone(), series)
        })
        .collect();
    let parameters = fits
        .iter()
        .filter(|(_, maps)| maps.is_valid(i))
        .map(|(title, maps)| (title.clone(), parameter_line(maps, i)))
        .collect();
    Some(ProbeData {
        pixel: (col, row),
        names,
        measured,
        half_angle_deg: half,
        predictions,
        parameters,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WardParams;
    use crate::model::maps::ParamSigma;

    #[test]
    fn the_parameter_line_gives_each_value_with_its_sd_where_there_is_one() {
        let mut m = SvbrdfMaps::uniform(
            2,
            1,
            2.0,
            1.0,
            &WardParams {
                diffuse: [0.5; 3],
                specular: [0.8; 3],
                f0: 0.5,
                sigma_x: 0.1,
                sigma_y: 0.2,
            },
        );
        let plain = parameter_line(&m, 0);
        assert!(
            plain.contains("a_d 0.500,") && !plain.contains('±'),
            "{plain}"
        );
        m.uncertainty = Some(vec![
            ParamSigma {
                normal_deg: 1.25,
                ln_sigma_x: 0.05,
                ..ParamSigma::CAP
            };
            2
        ]);
        let line = parameter_line(&m, 1);
        assert!(line.contains("ln σx -2.30 ± 0.05"), "{line}");
        assert!(line.contains("normal zenith 0.0° ± 1.2"), "{line}");
        assert!(line.contains("a_s×F0 0.400 ± 1.000"), "{line}");
    }
}
