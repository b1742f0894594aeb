//! The model file: `svbrdf-net\n`, a little-endian u32 header length, a JSON
//! header ([`ModelHeader`]: format version, network shape and variant, training
//! record) and burn's burnpack bytes of the weights. Written atomically.

use super::net::{Net, NetConfig, Variant};
use crate::io::atomic::write_bytes_atomically;
use crate::io::error::{FormatError, Result};
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The first bytes of every model file.
pub const MAGIC: &[u8] = crate::io::output::MODEL_MAGIC;
/// The model file format this program writes and reads.
pub const MODEL_FORMAT_VERSION: u32 = 4;

/// What a model file says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelHeader {
    /// [`MODEL_FORMAT_VERSION`] of the writer.
    pub format_version: u32,
    /// The network's shape and variant.
    pub config: NetConfig,
    /// Observations per pixel seen in training (min, max), for coverage warnings.
    pub training_tokens: (usize, usize),
    /// Free-form training record (command, set, steps, seed, wall time, losses).
    #[serde(default)]
    pub training: serde_json::Value,
}

/// Writes `net` with `header` to `path` atomically.
pub fn save_model(path: &Path, net: Net, header: &ModelHeader) -> Result<()> {
    let weights = net
        .into_record()
        .into_bytes()
        .map_err(|e| FormatError::invalid(path, format!("cannot serialise the weights: {e:?}")))?;
    let json = serde_json::to_vec_pretty(header)
        .map_err(|e| FormatError::invalid(path, format!("cannot serialise the header: {e}")))?;
    let mut bytes = Vec::with_capacity(MAGIC.len() + 4 + json.len() + weights.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&(json.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&json);
    bytes.extend_from_slice(&weights);
    write_bytes_atomically(path, &bytes)
}

/// Reads only the header of a model file (checks magic and version).
pub fn parse_header(path: &Path, bytes: &[u8]) -> Result<(ModelHeader, usize)> {
    if bytes.len() < MAGIC.len() + 4 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(FormatError::invalid(
            path,
            "not an svbrdf-inspector model file (expected it to start with \"svbrdf-net\")",
        ));
    }
    let n = u32::from_le_bytes(bytes[MAGIC.len()..MAGIC.len() + 4].try_into().unwrap()) as usize;
    let start = MAGIC.len() + 4;
    let end = start
        .checked_add(n)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            FormatError::invalid(
                path,
                format!(
                    "header of {n} bytes runs past the end of the file ({} bytes)",
                    bytes.len()
                ),
            )
        })?;
    let value: serde_json::Value = serde_json::from_slice(&bytes[start..end])
        .map_err(|e| FormatError::invalid(path, format!("header is not JSON: {e}")))?;
    let version = value
        .get("format_version")
        .and_then(serde_json::Value::as_u64);
    if version != Some(u64::from(MODEL_FORMAT_VERSION)) {
        return Err(FormatError::UnknownVersion {
            path: path.into(),
            what: "model format version",
            found: version.map_or_else(|| "none".into(), |v| v.to_string()),
            supported: MODEL_FORMAT_VERSION.to_string(),
        });
    }
    if let Some(v) = value
        .pointer("/config/variant")
        .and_then(serde_json::Value::as_str)
        && Variant::parse(v).is_none()
    {
        return Err(FormatError::UnknownVersion {
            path: path.into(),
            what: "network variant",
            found: v.into(),
            supported: "patch, pixel".into(),
        });
    }
    let header: ModelHeader = serde_json::from_value(value).map_err(|e| {
        FormatError::invalid(path, format!("header does not describe a network: {e}"))
    })?;
    // The network is built from the header's shape before the weights are read:
    // a shape the weights in this file cannot fill is refused before anything
    // is allocated from it.
    let c = &header.config;
    if c.encoder_width != super::net::ENCODER_WIDTH
        || !(1..=256).contains(&c.channels)
        || c.blocks > 64
    {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "network shape encoder {} x channels {} x blocks {}: expected encoder {}, 1-256 channels, at most 64 blocks",
                c.encoder_width,
                c.channels,
                c.blocks,
                super::net::ENCODER_WIDTH
            ),
        });
    }
    let weights_f32 = (c.channels * c.channels * 9 * (2 * c.blocks + 2)) as u64 * 4;
    if weights_f32
        > (bytes.len() as u64)
            .saturating_mul(4)
            .saturating_add(1 << 20)
    {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!(
                "a network of {} channels and {} blocks needs about {weights_f32} bytes of weights; the file has {}",
                c.channels,
                c.blocks,
                bytes.len()
            ),
        });
    }
    Ok((header, end))
}

/// Loads a model from bytes (`path` names it in errors); `expect` refuses a
/// model of another variant.
pub fn load_model_bytes(
    path: &Path,
    bytes: &[u8],
    expect: Option<Variant>,
    device: &Device,
) -> Result<(Net, ModelHeader)> {
    let (header, end) = parse_header(path, bytes)?;
    if let Some(v) = expect
        && v != header.config.variant
    {
        return Err(FormatError::UnknownVersion {
            path: path.into(),
            what: "network variant",
            found: header.config.variant.name().into(),
            supported: v.name().into(),
        });
    }
    // burn's reader may panic on damaged weights; that is an error naming the file.
    let weights = bytes[end..].to_vec();
    let record = std::panic::catch_unwind(move || {
        ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(weights))
    })
    .map_err(|_| FormatError::invalid(path, "weights do not read: damaged data"))?
    .map_err(|e| FormatError::invalid(path, format!("weights do not read: {e:?}")))?;
    // The initial weights are replaced by the record; `seeded` only because it
    // draws from burn's process-global generator under the lock every
    // initialisation shares, so loading a model never disturbs a reproducible
    // initialisation running on another thread (it made training resume
    // nondeterministic when tests ran in parallel).
    let net = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        Net::seeded(&header.config, device, 0).try_load_record(record)
    }))
    .map_err(|_| {
        FormatError::invalid(
            path,
            "weights do not fit the network of the header: damaged data",
        )
    })?
    .map_err(|e| {
        FormatError::invalid(
            path,
            format!("weights do not fit the network of the header: {e:?}"),
        )
    })?;
    // A diverged training run (NaN or infinite weights) is no model: refused
    // here, so no fit ever computes with it.
    if let Some(bad) = non_finite_weights(&net) {
        return Err(FormatError::invalid(
            path,
            format!("{bad} weights are NaN or infinite (a training run that diverged?); refused"),
        ));
    }
    Ok((net, header))
}

/// How many weights of `net` are not finite, if any.
fn non_finite_weights(net: &Net) -> Option<usize> {
    struct Count(usize);
    impl burn::module::ModuleVisitor for Count {
        fn visit_float<const D: usize>(
            &mut self,
            param: &burn::module::Param<burn::tensor::Tensor<D>>,
        ) {
            let data = param.val().into_data();
            self.0 += data.iter::<f32>().filter(|v| !v.is_finite()).count();
        }
    }
    let mut c = Count(0);
    burn::module::Module::visit(net, &mut c);
    (c.0 > 0).then_some(c.0)
}

/// Loads a model file.
pub fn load_model(
    path: &Path,
    expect: Option<Variant>,
    device: &Device,
) -> Result<(Net, ModelHeader)> {
    let bytes = std::fs::read(path).map_err(|e| FormatError::io(path, "reading the model", e))?;
    load_model_bytes(path, &bytes, expect, device)
}
