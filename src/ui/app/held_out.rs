//! Which observations the loaded fits never saw (`fit --hold-out`): read by
//! the loader on its worker, shown in the chooser, the panel titles and the
//! probe.

#[allow(clippy::wildcard_imports)]
use super::*;

/// Which observations the fit `name` of `material` held out (`None` where
/// it has no hold-out record). Reads its `fit.json`: worker threads only.
pub(super) fn mask(material: &Material, name: &str) -> Option<Vec<bool>> {
    crate::fit::holdout::recorded(&crate::io::fits::fit_path(&material.files.dir, name))
        .map(|h| h.observation_mask(material))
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
                    .readable()
                    .filter(|(name, _)| !FitRole::GroundTruth.is(name))
                    .map(|(name, _)| fit_title(name))
                    .collect();
            }
            l.fits
                .iter()
                .filter(|f| f.held_out.as_ref().and_then(|m| m.get(k)) == Some(&true))
                .map(|f| fit_title(&f.name))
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
