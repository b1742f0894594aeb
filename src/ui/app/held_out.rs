//! Which observations the loaded fits never saw (`fit --hold-out`): read by
//! the loader on its worker, shown in the chooser, the panel titles and the
//! probe.

#[allow(clippy::wildcard_imports)]
use super::*;

/// Which observations each fit of `fits` held out (the fits without a
/// hold-out record are left out). Reads `fit.json`s: worker threads only.
pub(super) fn masks(
    material: &Material,
    fits: &[(String, Result<Arc<SvbrdfMaps>, String>)],
) -> Vec<(String, Vec<bool>)> {
    fits.iter()
        .filter(|(_, r)| r.is_ok())
        .filter_map(|(name, _)| {
            let h = crate::fit::holdout::recorded(&crate::io::fits::fit_path(
                &material.files.dir,
                name,
            ))?;
            Some((name.clone(), h.observation_mask(material)))
        })
        .collect()
}

impl InspectorApp {
    /// The fits (by panel title) that never saw observation `k`: held out
    /// by `fit --hold-out`, or every fit (not the ground truth) where it is
    /// an LLS image, which no fit reads.
    #[must_use]
    pub fn held_out_by(&self, k: usize) -> Vec<String> {
        self.loaded.as_ref().map_or_else(Vec::new, |l| {
            if self.is_lls(k) {
                return l
                    .fits
                    .iter()
                    .filter(|(name, r)| r.is_ok() && name != crate::io::fits::GROUND_TRUTH)
                    .map(|(name, _)| fit_title(name))
                    .collect();
            }
            l.held_out
                .iter()
                .filter(|(_, mask)| mask.get(k) == Some(&true))
                .map(|(name, _)| fit_title(name))
                .collect()
        })
    }

    /// Whether observation `k` is a linear-light-source image.
    #[must_use]
    pub fn is_lls(&self, k: usize) -> bool {
        self.loaded.as_ref().is_some_and(|l| {
            l.observations
                .get(k)
                .is_some_and(|o| o.stack == crate::rerender::Stack::Lls)
        })
    }
}
