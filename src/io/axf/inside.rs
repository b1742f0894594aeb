//! Only what is inside an AxF file is read: the checks that refuse, before a
//! byte of it is read, data an HDF5 file can point at elsewhere (external raw
//! storage, virtual datasets, external, soft and user-defined links).

use super::h5err;
use crate::io::error::{FormatError, Result};
use rust_hdf5::H5Group;
use std::path::Path;

/// Refuses a link that leaves the file or resolves by name: only hard links
/// (what the vendor SDK, h5py and our writer make) are followed.
pub(super) fn check_hard_link(
    path: &Path,
    parent: &H5Group,
    name: &str,
    shown: &str,
) -> Result<()> {
    use rust_hdf5::LinkClass;
    match parent.link_class(name) {
        Ok(LinkClass::Hard) => Ok(()),
        Ok(LinkClass::External { file, path: target }) => Err(FormatError::Unsupported {
            path: path.into(),
            what: format!(
                "{shown} is an external link to {target:?} in {file:?}; an AxF must hold its own data (refused, not followed)"
            ),
        }),
        Ok(LinkClass::Soft { path: target }) => Err(FormatError::Unsupported {
            path: path.into(),
            what: format!(
                "{shown} is a soft link to {target:?}; this program follows hard links only"
            ),
        }),
        Ok(other) => Err(FormatError::Unsupported {
            path: path.into(),
            what: format!("{shown} is a {other:?} link; this program follows hard links only"),
        }),
        Err(e) => Err(h5err(path, shown, e)),
    }
}

/// A sub-group reached through a hard link only.
pub(super) fn hard_group(
    path: &Path,
    parent: &H5Group,
    name: &str,
    shown: &str,
) -> Result<H5Group> {
    check_hard_link(path, parent, name, shown)?;
    parent.group(name).map_err(|e| h5err(path, shown, e))
}

/// Refuses a dataset whose raw data is not stored in this file: an external
/// file list (which would read another file's bytes, or block on a FIFO) or a
/// virtual dataset (whose elements come from other datasets, maybe in other
/// files). Checked before any value is read.
pub(super) fn check_storage(path: &Path, ds: &rust_hdf5::H5Dataset, shown: &str) -> Result<()> {
    let layout = ds.storage_layout().map_err(|e| h5err(path, shown, e))?;
    if layout == rust_hdf5::StorageLayout::Virtual {
        return Err(FormatError::Unsupported {
            path: path.into(),
            what: format!(
                "{shown} is a virtual dataset (its values come from other datasets); an AxF must hold its own data (refused)"
            ),
        });
    }
    let external = ds.external_files().map_err(|e| h5err(path, shown, e))?;
    if let Some(first) = external.first() {
        return Err(FormatError::Unsupported {
            path: path.into(),
            what: format!(
                "{shown} keeps its values in {} external file(s) (the first {:?}); an AxF must hold its own data (refused, nothing read from them)",
                external.len(),
                first.name
            ),
        });
    }
    Ok(())
}
