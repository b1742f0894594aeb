//! One resource of an AxF material: where its dataset is (hard links only,
//! its storage inside the file: `inside`), its shape and physical size, and
//! its values decoded on demand, after every shape has been checked.

use super::inside::{check_hard_link, check_storage, hard_group};
use super::{attr_f32, h5err};
use crate::io::error::{FormatError, Result};
use rust_hdf5::{H5File, H5Group};
use std::path::Path;

/// A dataset's values as f32 from f16, f32, f64 or integer storage.
fn dataset_f32(ds: &rust_hdf5::H5Dataset) -> rust_hdf5::Result<Vec<f32>> {
    match ds.read_numeric_as::<f32>() {
        Ok(v) => Ok(v),
        Err(first) => ds
            .read_numeric_as::<f64>()
            .map(|v| v.into_iter().map(|x| x as f32).collect())
            .or_else(|_| {
                ds.read_numeric_as::<i64>()
                    .map(|v| v.into_iter().map(|x| x as f32).collect())
            })
            .map_err(|_| first),
    }
}

/// One resource: its dataset (not read yet: every shape is checked before
/// any value is decoded), (height, width, channels) and physical size.
pub(super) struct Resource {
    ds: rust_hdf5::H5Dataset,
    name: String,
    pub(super) shape: (usize, usize, usize),
    pub(super) size_mm: Option<(f32, f32)>,
}

impl Resource {
    /// Decodes its values (f32, height x width x channels).
    pub(super) fn values(&self, path: &Path) -> Result<Vec<f32>> {
        let values =
            dataset_f32(&self.ds).map_err(|e| h5err(path, &format!("{}/Data", self.name), e))?;
        let (h, w, c) = self.shape;
        if values.len() != h * w * c {
            return Err(FormatError::invalid(
                path,
                format!(
                    "{}/Data holds {} values for shape {:?}",
                    self.name,
                    values.len(),
                    self.shape
                ),
            ));
        }
        Ok(values)
    }

    pub(super) fn len(&self) -> usize {
        self.shape.0 * self.shape.1 * self.shape.2
    }
}

pub(super) fn resource(
    path: &Path,
    file: &H5File,
    base: &str,
    res: &H5Group,
    name: &str,
) -> Result<Option<Resource>> {
    let mut g: Option<H5Group> = None;
    for part in name.split('/') {
        let parent = g.as_ref().unwrap_or(res);
        let names = parent.group_names().map_err(|e| h5err(path, name, e))?;
        if !names.iter().any(|n| n == part) {
            return Ok(None);
        }
        g = Some(hard_group(path, parent, part, name)?);
    }
    let Some(g) = g else { return Ok(None) };
    let shown = format!("{name}/Data");
    check_hard_link(path, &g, "Data", &shown)?;
    let ds = file
        .dataset(&format!("{base}/{name}/Data"))
        .map_err(|e| h5err(path, &shown, e))?;
    check_storage(path, &ds, &shown)?;
    let shape = ds.shape();
    // Nothing is allocated from the dataset's claimed shape before the file's
    // size can back it (deflate cannot expand more than 1032:1; values widen to
    // at most 8 bytes while read).
    let claimed = shape
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64))
        .and_then(|n| n.checked_mul(8))
        .unwrap_or(u64::MAX);
    let file_len = std::fs::metadata(path).map_or(0, |m| m.len());
    let possible = file_len.saturating_mul(1100).saturating_add(1 << 16);
    if claimed > possible {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "{name}/Data claims shape {shape:?} ({claimed} bytes as read), but a {file_len}-byte file can hold at most {possible}"
            ),
        });
    }
    let shape = match shape.as_slice() {
        [h, w, c] => (*h, *w, *c),
        [h, w] => (*h, *w, 1),
        [n] => (1, 1, *n),
        [] => (1, 1, 1),
        other => {
            return Err(FormatError::invalid(
                path,
                format!("{name}/Data has shape {other:?}, expected [height, width, channels]"),
            ));
        }
    };
    let size_mm = attr_f32(&g, "WidthMM").zip(attr_f32(&g, "HeightMM"));
    Ok(Some(Resource {
        ds,
        name: name.to_string(),
        shape,
        size_mm,
    }))
}
