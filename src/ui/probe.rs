//! The pixel probe: one pixel's measured values over every point-lit
//! observation beside what each fit predicts for them (the measurement model of
//! docs/model.md#measurement-model), in observation order or sorted by half-angle.

use crate::io::observations::is_valid;
use crate::io::ubofab::Material;
use crate::model::SvbrdfMaps;
use crate::rerender::{MeasuredImage, Stack, observations};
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
    let obs = observations(m);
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
    Some(ProbeData {
        pixel: (col, row),
        names,
        measured,
        half_angle_deg: half,
        predictions,
    })
}
