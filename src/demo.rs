//! The built-in demo set: a small simulated test set created on first run in the
//! user's data directory (never in the source tree, never downloaded). Each
//! material is built beside its name and renamed into place, so the window can
//! show the first one while the rest are made and an interrupted first run
//! resumes; `.complete` says the set is done.

use crate::io::error::{FormatError, Result};
use crate::model::FitRole;
use crate::sim::{SetSpec, simulate_set};
use std::path::{Path, PathBuf};

/// Environment variable that overrides the data directory (tests, CI, portable use).
pub const DATA_DIR_ENV: &str = "SVBRDF_INSPECTOR_DATA";

/// The folder name of the current demo set (bumped when the simulator changes).
pub const DEMO_NAME: &str = "demo-set-v2";

/// The program's data directory.
#[must_use]
pub fn data_dir() -> PathBuf {
    if let Some(d) = std::env::var_os(DATA_DIR_ENV) {
        return PathBuf::from(d);
    }
    directories::ProjectDirs::from("org", "svbrdf-inspector", "svbrdf-inspector").map_or_else(
        || std::env::temp_dir().join("svbrdf-inspector"),
        |p| p.data_dir().to_path_buf(),
    )
}

/// Where the demo set lives.
#[must_use]
pub fn demo_dir() -> PathBuf {
    data_dir().join(DEMO_NAME)
}

/// The demo set's specification: 8 materials of 128 px (every family but coated
/// plastic), the default noise and seed. Each gets its learned fit (OURS) when
/// the set is created.
#[must_use]
pub fn demo_spec() -> SetSpec {
    SetSpec::default()
}

/// The hold-out rule of the demo set's fits (every eighth point-lit image is
/// never fitted), so the first set a new user opens reports held-out error
/// beside the in-sample one.
pub const DEMO_HOLD_OUT: &str = "every:8";

/// [`DEMO_HOLD_OUT`] as a rule.
#[must_use]
pub fn demo_hold_out() -> crate::fit::holdout::HoldOutRule {
    DEMO_HOLD_OUT
        .parse()
        .expect("the demo's hold-out rule is well formed")
}

/// True if the demo set exists completely.
#[must_use]
pub fn demo_ready(dir: &Path) -> bool {
    dir.join(".complete").is_file()
}

/// Creates the demo set at `dir` unless it is already there: each material
/// lands in `dir` complete, one after another (renamed into place, so a viewer
/// can open the set while the rest follow, and a killed first run resumes),
/// then each gets its learned fit (OURS), then `.complete` marks the set done.
/// `progress(fraction, what)` returns false to cancel.
pub fn ensure_demo(
    dir: &Path,
    spec: &SetSpec,
    progress: &mut dyn FnMut(f32, String) -> bool,
) -> Result<PathBuf> {
    if demo_ready(dir) {
        return Ok(dir.to_path_buf());
    }
    // An earlier attempt is ours (its simulate.json says so) and is resumed;
    // a folder of anyone else's under that name is never touched.
    if crate::io::output::ours(dir, crate::io::output::OutputKind::SimulatedSet).is_none()
        && std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some())
    {
        return Err(FormatError::OutputRefused {
            path: dir.into(),
            reason: format!(
                "it holds {}, not a demo set of this program; move it or set SVBRDF_INSPECTOR_DATA",
                crate::io::output::describe(dir)
            ),
        });
    }
    let n = spec.materials.max(1);
    // Simulation is most of the work; the learned fits take the last 20 %.
    let dirs = simulate_set(dir, spec, &mut |done, total, f| {
        progress(
            0.8 * (done as f32 + f) / total.max(1) as f32,
            format!("simulating material {} of {total}", (done + 1).min(total)),
        )
    })?;
    for (k, d) in dirs.iter().enumerate() {
        let out = d.join("fits").join(FitRole::Learned.name());
        if out.join("fit.json").is_file() {
            continue;
        }
        if !progress(
            0.8 + 0.2 * k as f32 / n as f32,
            format!("learned fit of material {} of {n}", k + 1),
        ) {
            return Err(FormatError::Cancelled { path: d.clone() });
        }
        let mut material = crate::io::ubofab::Material::load(
            d,
            crate::io::ubofab::LoadOptions {
                measurements: true,
                lls: false,
            },
            &mut |_| true,
        )?;
        let held =
            crate::fit::holdout::HeldOut::apply_to_material(&mut material, &demo_hold_out())?;
        let prepared = crate::io::output::prepare(
            &out,
            crate::io::output::OutputKind::MapsFolder,
            &crate::io::output::OutputOptions::replace_own(),
        )?;
        let model = crate::learned::LearnedModel::shipped(crate::learned::Variant::Patch)?;
        let source = crate::learned::tokens::TokenSource::new(&material);
        crate::learned::run::fit_source_and_write(
            d,
            &source,
            &model,
            Some(&held),
            prepared,
            &mut |_, _| true,
            &|_| {},
        )?;
    }
    crate::io::atomic::write_bytes_atomically(
        &dir.join(".complete"),
        b"svbrdf-inspector demo set\n",
    )?;
    progress(1.0, "done".into());
    Ok(dir.to_path_buf())
}
