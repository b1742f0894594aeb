//! The report's CSV: one row per material with the JSON's numbers
//! (docs/formats.md#reports).

use super::{PAIRS, PARAM_PAIRS, Report};
use crate::model::FitRole;

/// The CSV of a report: one row per material, empty cells where a pair is missing.
#[must_use]
pub fn to_csv(report: &Report) -> String {
    let mut head = vec!["material".to_string(), "observations".into()];
    for p in PAIRS {
        head.push(format!("mad_{p}"));
    }
    for p in PAIRS {
        head.push(format!("rmse_{p}"));
    }
    head.push(format!("mad_{}", super::NOISE_FLOOR));
    head.push(format!("rmse_{}", super::NOISE_FLOOR));
    for p in PARAM_PAIRS {
        for f in [
            "diffuse_mae",
            "specular_mae",
            "log_sigma_mae",
            "normal_deg",
            "anisotropy_deg",
        ] {
            head.push(format!("{p}_{f}"));
        }
    }
    // The hold-out split (empty cells where no fit held observations out).
    head.push("observations_fitted".into());
    head.push("observations_held_out".into());
    for p in PAIRS {
        for f in [
            "mad_fitted",
            "mad_held_out",
            "mad_held_out_ratio",
            "rmse_fitted",
            "rmse_held_out",
        ] {
            head.push(format!("{f}_{p}"));
        }
    }
    // Each role's median and 95th percentile sd per parameter (empty cells
    // where a fit has no uncertainty).
    for role in [FitRole::Reference.name(), FitRole::Learned.name()] {
        for name in crate::model::maps::ParamSigma::NAMES {
            head.push(format!("{role}_sd_{name}_median"));
            head.push(format!("{role}_sd_{name}_p95"));
        }
    }
    head.push("regions_ref_unsure".into());
    head.push("regions_within_error".into());
    // The linear-light-source images, never fitted (empty where none).
    head.push("observations_lls".into());
    for p in PAIRS.iter().chain(&[super::NOISE_FLOOR]) {
        head.push(format!("mad_lls_{p}"));
        head.push(format!("rmse_lls_{p}"));
    }
    // Mean FLIP (docs/metrics.md#perceptual-errors).
    for p in PAIRS.iter().chain(&[super::NOISE_FLOOR]) {
        head.push(format!("flip_{p}"));
    }
    let mut out = head.join(",") + "\n";
    let fmt = |v: Option<f64>| v.map(|x| format!("{x:.6e}")).unwrap_or_default();
    for m in &report.materials {
        let mut row = vec![m.name.replace(',', "_"), m.observations.to_string()];
        for p in PAIRS {
            row.push(fmt(m.mad.get(p).copied()));
        }
        for p in PAIRS {
            row.push(fmt(m.rmse.get(p).copied()));
        }
        row.push(fmt(m.mad.get(super::NOISE_FLOOR).copied()));
        row.push(fmt(m.rmse.get(super::NOISE_FLOOR).copied()));
        for p in PARAM_PAIRS {
            let e = m.params.get(p);
            for v in [
                e.map(|e| e.diffuse_mae),
                e.map(|e| e.specular_mae),
                e.map(|e| e.log_sigma_mae),
                e.map(|e| e.normal_deg),
                e.map(|e| e.anisotropy_deg),
            ] {
                row.push(fmt(v));
            }
        }
        let h = m.held_out.as_ref();
        row.push(
            h.map(|h| h.observations_fitted.to_string())
                .unwrap_or_default(),
        );
        row.push(
            h.map(|h| h.observations_held_out.to_string())
                .unwrap_or_default(),
        );
        for p in PAIRS {
            row.push(fmt(h.and_then(|h| h.mad_fitted.get(p).copied())));
            row.push(fmt(h.and_then(|h| h.mad_held_out.get(p).copied())));
            row.push(fmt(h.and_then(|h| h.mad_ratio(p))));
            row.push(fmt(h.and_then(|h| h.rmse_fitted.get(p).copied())));
            row.push(fmt(h.and_then(|h| h.rmse_held_out.get(p).copied())));
        }
        for role in [FitRole::Reference.name(), FitRole::Learned.name()] {
            let u = m.uncertainty.get(role);
            for name in crate::model::maps::ParamSigma::NAMES {
                let v = u.and_then(|u| u.get(name));
                row.push(fmt(v.map(|v| v[0])));
                row.push(fmt(v.map(|v| v[1])));
            }
        }
        row.push(
            m.regions
                .map(|r| r.ref_unsure.to_string())
                .unwrap_or_default(),
        );
        row.push(
            m.regions
                .map(|r| r.within_error.to_string())
                .unwrap_or_default(),
        );
        let l = m.lls.as_ref();
        row.push(l.map(|l| l.observations.to_string()).unwrap_or_default());
        for p in PAIRS.iter().chain(&[super::NOISE_FLOOR]) {
            row.push(fmt(l.and_then(|l| l.mad.get(*p).copied())));
            row.push(fmt(l.and_then(|l| l.rmse.get(*p).copied())));
        }
        for p in PAIRS.iter().chain(&[super::NOISE_FLOOR]) {
            row.push(fmt(m.flip.get(*p).copied()));
        }
        out += &(row.join(",") + "\n");
    }
    out
}
