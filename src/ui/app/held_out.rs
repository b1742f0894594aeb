//! Which observations the loaded fits never saw (`fit --hold-out`): read by
//! the loader on its worker, shown in the chooser, the panel titles and the
//! probe.

use super::view::ViewContext;
#[allow(clippy::wildcard_imports)]
use super::*;

/// Which observations the fit `name` of `material` held out (`None` where
/// it has no hold-out record). Reads its `fit.json`: worker threads only.
pub(super) fn mask(material: &Material, name: &str) -> Option<Vec<bool>> {
    crate::fit::holdout::recorded(&crate::io::fits::fit_path(&material.files.dir, name))
        .map(|h| h.observation_mask(material))
}

impl MaterialView {
    /// The fits (by panel title) that never saw observation `k`: held out
    /// by `fit --hold-out`, or every fit (not the ground truth) where it is
    /// an LLS image, which no fit reads.
    #[must_use]
    pub(in crate::ui::app) fn held_out_by(cx: &ViewContext, k: usize) -> Vec<String> {
        held_out_by(cx.loaded, k)
    }

    /// Whether observation `k` is a linear-light-source image.
    #[must_use]
    pub(in crate::ui::app) fn is_lls(cx: &ViewContext, k: usize) -> bool {
        is_lls(cx.loaded, k)
    }
}

/// The fits (by panel title) of `l` that never saw observation `k`
/// ([`InspectorApp::held_out_by`]).
fn held_out_by(l: &super::Loaded, k: usize) -> Vec<String> {
    if is_lls(l, k) {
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
}

/// Whether observation `k` of `l` is a linear-light-source image.
fn is_lls(l: &super::Loaded, k: usize) -> bool {
    l.observations
        .get(k)
        .is_some_and(|o| o.stack == crate::rerender::Stack::Lls)
}

impl InspectorApp {
    /// The fits (by panel title) that never saw observation `k`: held out
    /// by `fit --hold-out`, or every fit (not the ground truth) where it is
    /// an LLS image, which no fit reads.
    #[must_use]
    pub fn held_out_by(&self, k: usize) -> Vec<String> {
        self.loaded
            .as_ref()
            .map_or_else(Vec::new, |l| held_out_by(l, k))
    }
}
