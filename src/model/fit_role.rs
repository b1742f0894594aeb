//! What a fit is to the inspector, told by its name (the folder under
//! `fits/`, or an AxF file beside the material): the one place that knows the
//! names `reference`, `learned`, `learned-network`, `ground-truth` and the
//! vendor's `*_svfresnel.axf`, and the one label each role has on panels,
//! legends, figures, tables and CSV columns (docs/metrics.md#fits-compared).

/// The role of a fit, from its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FitRole {
    /// The classical per-pixel optimiser's fit (`fits/reference`).
    Reference,
    /// The learned fit, network plus refinement (`fits/learned`).
    Learned,
    /// The network's maps alone (`fits/learned-network`).
    LearnedNetwork,
    /// The simulator's truth (`fits/ground-truth`): the user's data, never
    /// replaced by any command.
    GroundTruth,
    /// The scanner vendor's own fit (`*_svfresnel.axf` beside the material).
    VendorAxf,
    /// Any other fit folder or file, shown under its own name.
    Other,
}

impl FitRole {
    /// Every role with a fixed name, in the order panels show them.
    pub const NAMED: [Self; 4] = [
        Self::Reference,
        Self::Learned,
        Self::LearnedNetwork,
        Self::GroundTruth,
    ];

    /// The role of the fit called `name`.
    #[must_use]
    pub fn of(name: &str) -> Self {
        Self::NAMED
            .into_iter()
            .find(|r| r.name() == name)
            .unwrap_or_else(|| {
                if name.ends_with("_svfresnel.axf") {
                    Self::VendorAxf
                } else {
                    Self::Other
                }
            })
    }

    /// The folder name under `fits/` of a role with a fixed name ("" for the
    /// vendor's AxF and other fits, which keep their own names).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Learned => "learned",
            Self::LearnedNetwork => "learned-network",
            Self::GroundTruth => "ground-truth",
            Self::VendorAxf | Self::Other => "",
        }
    }

    /// The short label the role has everywhere it is shown ("" for other
    /// fits: they are shown under their names, see [`fit_label`]).
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Self::Reference => "REF",
            Self::Learned => "OURS",
            Self::LearnedNetwork => "OURS (network)",
            Self::GroundTruth => "GT",
            Self::VendorAxf => "PANT",
            Self::Other => "",
        }
    }

    /// Whether `name` is this role's fit.
    #[must_use]
    pub fn is(self, name: &str) -> bool {
        Self::of(name) == self
    }
}

/// The label of the fit called `name`: its role's label, or the name itself.
#[must_use]
pub fn fit_label(name: &str) -> String {
    match FitRole::of(name) {
        FitRole::Other => name.to_string(),
        role => role.label().to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_labels_are_distinct() {
        for r in FitRole::NAMED {
            assert_eq!(FitRole::of(r.name()), r);
            assert!(r.is(r.name()));
        }
        assert_eq!(FitRole::of("x_svfresnel.axf"), FitRole::VendorAxf);
        assert_eq!(FitRole::of("reference2"), FitRole::Other);
        assert_eq!(FitRole::of(""), FitRole::Other);
        assert_eq!(fit_label("learned"), "OURS");
        assert_eq!(fit_label("mine"), "mine");
        let mut labels: Vec<_> = FitRole::NAMED
            .into_iter()
            .chain([FitRole::VendorAxf])
            .map(FitRole::label)
            .collect();
        labels.sort_unstable();
        labels.dedup();
        assert_eq!(labels.len(), 5);
    }
}
