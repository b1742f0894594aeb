//! The identifiers this program writes into its outputs and recognises them by
//! (docs/outputs.md: by content, never by name). A leaf: the writers (`maps_folder`,
//! `axf`, `exr_io`, `eval`, `triage`, the model file) and the output rules
//! ([`super::output`]) both use it, so neither imports the other for it.

/// `format` of a maps folder's fit.json.
pub const FIT_FORMAT: &str = "svbrdf-inspector-fit";
/// `format` of an export folder's `export.json` (`export`).
pub const EXPORT_FORMAT: &str = "svbrdf-inspector-export";
/// `format` of an evaluation report (`eval --out`).
pub const REPORT_FORMAT: &str = "svbrdf-inspector-report";
/// `format` of one shard's part of a report (`eval --shard`).
pub const REPORT_PART_FORMAT: &str = "svbrdf-inspector-report-part";
/// `format` of a normal-error report (`eval --normals`).
pub const NORMALS_FORMAT: &str = "svbrdf-inspector-normal-errors";
/// How a report's CSV header row starts.
pub const REPORT_CSV_START: &str = "material,observations,mad_";
/// The header row of the window's `triage.csv` export.
/// The header row of an exported `regions.csv` (how an earlier export of
/// ours is recognised).
pub const REGIONS_CSV_HEADER: &str = "material,region,x,y,w,h,material_width,material_height\n";
pub const TRIAGE_CSV_HEADER: &str = "material,mad_learned_reference,mad_measured_reference,mad_measured_learned,rmse_learned_reference,rmse_measured_reference,rmse_measured_learned,worst_region_score,flag,note\n";
/// The first bytes of every learned-fit model file.
pub const MODEL_MAGIC: &[u8] = b"svbrdf-net\n";

/// The marker our PNG (tEXt `Software`) and EXR (string attribute) outputs carry.
pub const MARKER: &str = "svbrdf-inspector";
/// The EXR attribute that holds [`MARKER`] on our rendered images.
pub const EXR_MARKER_ATTRIBUTE: &str = "svbrdfInspectorOutput";

/// The float attribute of a scanner-layout EXR (docs/formats.md#clipped-samples)
/// saying that its values at or above it clipped at the sensor: lower bounds,
/// not measurements. A vendor file never has it; the simulator's
/// `--saturation` writes it.
pub const EXR_CLIP_LEVEL_ATTRIBUTE: &str = "clipLevel";
/// The file in a simulated set's (or capture's) folder that records how it was made.
pub const SET_MARKER: &str = "simulate.json";
/// `format` of a simulated capture's `simulate.json`.
pub const CAPTURE_FORMAT: &str = "svbrdf-inspector-simulated-capture";

/// True when `path` names an AxF file (by its extension: AxF files are
/// recognised by name, whoever wrote them; whether it is ours is
/// [`super::axf::producer`]'s question).
#[must_use]
pub fn is_axf(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("axf"))
}

/// The fit name of a material's ground truth (`fits/ground-truth`, what the
/// simulator writes): the user's data, never replaced by any command.
pub const GROUND_TRUTH: &str = crate::model::FitRole::GroundTruth.name();
