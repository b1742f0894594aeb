//! A small, bounded reader and writer of exactly the MATLAB v5 subset the scanner
//! calibration uses: numeric arrays (any real numeric class), 1 x 1 structs nested
//! to any depth, character arrays, and zlib-compressed elements, in little- or
//! big-endian files as `scipy.io.savemat` and MATLAB write them. Every length is
//! checked against the bytes that remain, so a damaged file gives an error, never
//! a huge allocation. (No maintained crate reads and writes v5 structs; `matfile`
//! reads numeric arrays only.)

use std::io::Read;

/// A value read from or written to a MAT file.
#[derive(Clone, Debug, PartialEq)]
pub enum MatValue {
    /// A real numeric array in column-major order, as f64.
    Numeric {
        /// Dimensions (at least 2).
        dims: Vec<usize>,
        /// Column-major data.
        data: Vec<f64>,
    },
    /// A 1 x 1 struct: fields in file order.
    Struct(Vec<(String, MatValue)>),
    /// A character array (a string).
    Char(String),
    /// Something this reader does not interpret (cell arrays, objects, sparse or
    /// complex arrays, struct arrays); kept so other fields still read.
    Unsupported(&'static str),
}

impl MatValue {
    /// A 1 x n row vector.
    #[must_use]
    pub fn row(data: Vec<f64>) -> Self {
        Self::Numeric {
            dims: vec![1, data.len()],
            data,
        }
    }

    /// A field of a struct by name.
    #[must_use]
    pub fn field(&self, name: &str) -> Option<&MatValue> {
        match self {
            Self::Struct(fields) => fields.iter().find(|(n, _)| n == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The numeric data and dimensions, if numeric.
    #[must_use]
    pub fn numeric(&self) -> Option<(&[usize], &[f64])> {
        match self {
            Self::Numeric { dims, data } => Some((dims, data)),
            _ => None,
        }
    }
}

/// Why a MAT file could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MatError {
    /// Not a MATLAB 5 file (v4 and v7.3/HDF5 files land here).
    #[error("not a MATLAB 5 file: {0}")]
    NotV5(String),
    /// A structural problem at a byte offset.
    #[error("damaged at byte {offset}: {what}")]
    Damaged {
        /// Offset of the element.
        offset: usize,
        /// What is wrong.
        what: String,
    },
}

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;
const MI_UTF16: u32 = 17;

const MX_STRUCT: u8 = 2;
const MX_CHAR: u8 = 4;
const MX_DOUBLE: u8 = 6;

/// The deepest struct nesting we follow.
const MAX_DEPTH: usize = 32;
/// The largest decompressed element we accept, relative to its compressed size
/// (zlib cannot exceed about 1032:1).
const MAX_INFLATE_RATIO: usize = 1100;

struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    base: usize,
    big_endian: bool,
}

impl<'a> Cursor<'a> {
    fn err(&self, what: impl Into<String>) -> MatError {
        MatError::Damaged {
            offset: self.base + self.pos,
            what: what.into(),
        }
    }

    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], MatError> {
        if n > self.remaining() {
            return Err(self.err(format!(
                "element of {n} bytes but only {} remain",
                self.remaining()
            )));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn u32(&mut self) -> Result<u32, MatError> {
        let b: [u8; 4] = self
            .take(4)?
            .try_into()
            .map_err(|_| self.err("short read"))?;
        Ok(if self.big_endian {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    /// Reads a data element tag and returns (type, payload).
    fn element(&mut self) -> Result<(u32, &'a [u8]), MatError> {
        let first = self.u32()?;
        if first >> 16 != 0 {
            // Small data element: type and size share the first word, data the second.
            let (ty, n) = (first & 0xffff, (first >> 16) as usize);
            if n > 4 {
                return Err(self.err("small element longer than 4 bytes"));
            }
            let data = self.take(4)?;
            return Ok((ty, &data[..n]));
        }
        let n = self.u32()? as usize;
        let data = self.take(n)?;
        if first != MI_COMPRESSED {
            let pad = (8 - n % 8) % 8;
            let pad = pad.min(self.remaining());
            self.take(pad)?;
        }
        Ok((first, data))
    }
}

fn numbers(ty: u32, data: &[u8], big: bool, at: &Cursor<'_>) -> Result<Vec<f64>, MatError> {
    macro_rules! conv {
        ($t:ty, $n:expr) => {{
            if data.len() % $n != 0 {
                return Err(at.err("numeric data length is not a multiple of its type size"));
            }
            data.chunks_exact($n)
                .map(|c| {
                    let a: [u8; $n] = c.try_into().unwrap_or([0; $n]);
                    (if big {
                        <$t>::from_be_bytes(a)
                    } else {
                        <$t>::from_le_bytes(a)
                    }) as f64
                })
                .collect()
        }};
    }
    Ok(match ty {
        MI_INT8 => data.iter().map(|&b| b as i8 as f64).collect(),
        MI_UINT8 | MI_UTF8 => data.iter().map(|&b| b as f64).collect(),
        MI_INT16 => conv!(i16, 2),
        MI_UINT16 | MI_UTF16 => conv!(u16, 2),
        MI_INT32 => conv!(i32, 4),
        MI_UINT32 => conv!(u32, 4),
        MI_SINGLE => conv!(f32, 4),
        MI_DOUBLE => conv!(f64, 8),
        MI_INT64 => conv!(i64, 8),
        MI_UINT64 => conv!(u64, 8),
        other => return Err(at.err(format!("unknown numeric data type {other}"))),
    })
}

fn parse_matrix(
    payload: &[u8],
    base: usize,
    big: bool,
    depth: usize,
) -> Result<(String, MatValue), MatError> {
    let mut c = Cursor {
        bytes: payload,
        pos: 0,
        base,
        big_endian: big,
    };
    if depth > MAX_DEPTH {
        return Err(c.err("structs nested too deeply"));
    }
    if payload.is_empty() {
        return Ok((
            String::new(),
            MatValue::Numeric {
                dims: vec![0, 0],
                data: vec![],
            },
        ));
    }
    let (ty, flags) = c.element()?;
    if ty != MI_UINT32 || flags.len() < 8 {
        return Err(c.err("array flags missing"));
    }
    let flag_word = if big {
        u32::from_be_bytes([flags[0], flags[1], flags[2], flags[3]])
    } else {
        u32::from_le_bytes([flags[0], flags[1], flags[2], flags[3]])
    };
    let class = (flag_word & 0xff) as u8;
    let complex = flag_word & 0x800 != 0;
    let (ty, dims_raw) = c.element()?;
    if ty != MI_INT32 {
        return Err(c.err("dimensions missing"));
    }
    let dims: Vec<usize> = numbers(MI_INT32, dims_raw, big, &c)?
        .into_iter()
        .map(|d| {
            if d < 0.0 {
                Err(c.err("negative dimension"))
            } else {
                Ok(d as usize)
            }
        })
        .collect::<Result<_, _>>()?;
    let count = dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| c.err("dimensions overflow"))?;
    let (_, name_raw) = c.element()?;
    let name = String::from_utf8_lossy(name_raw)
        .trim_end_matches('\0')
        .to_string();
    let value = match class {
        MX_STRUCT => {
            let (_, len_raw) = c.element()?;
            let name_len = numbers(MI_INT32, len_raw, big, &c)?
                .first()
                .copied()
                .unwrap_or(0.0) as usize;
            let (_, names_raw) = c.element()?;
            if name_len == 0 || names_raw.len() % name_len != 0 {
                return Err(c.err("struct field names malformed"));
            }
            let field_names: Vec<String> = names_raw
                .chunks(name_len)
                .map(|n| {
                    String::from_utf8_lossy(n)
                        .trim_end_matches('\0')
                        .to_string()
                })
                .collect();
            if count != 1 {
                return Ok((name, MatValue::Unsupported("struct array")));
            }
            let mut fields = Vec::with_capacity(field_names.len());
            for f in field_names {
                let at = c.base + c.pos;
                let (ty, sub) = c.element()?;
                if ty != MI_MATRIX {
                    return Err(c.err(format!("field {f} is not a matrix element")));
                }
                let (_, v) = parse_matrix(sub, at + 8, big, depth + 1)?;
                fields.push((f, v));
            }
            MatValue::Struct(fields)
        }
        MX_CHAR => {
            let (ty, data) = c.element()?;
            let codes = numbers(ty, data, big, &c)?;
            MatValue::Char(
                codes
                    .into_iter()
                    .map(|u| char::from_u32(u as u32).unwrap_or('\u{fffd}'))
                    .collect(),
            )
        }
        MX_DOUBLE..=15 if !complex => {
            let (ty, data) = c.element()?;
            let values = numbers(ty, data, big, &c)?;
            if values.len() != count {
                return Err(c.err(format!(
                    "array {name:?} has {} values, its dimensions need {count}",
                    values.len()
                )));
            }
            MatValue::Numeric { dims, data: values }
        }
        _ => MatValue::Unsupported(if complex {
            "complex array"
        } else {
            "cell, object or sparse array"
        }),
    };
    Ok((name, value))
}

/// Parses a whole MAT v5 file into its top-level named variables.
pub fn parse(bytes: &[u8]) -> Result<Vec<(String, MatValue)>, MatError> {
    parse_bounded(bytes, 1 << 28)
}

/// [`parse`], inflating at most `max_inflated` bytes over all compressed
/// elements: a caller that knows how big its variables can be (a normal map
/// of the capture's size, a calibration's few hundred vectors) refuses a
/// small file that would inflate to gigabytes before it holds them.
pub fn parse_bounded(
    bytes: &[u8],
    max_inflated: usize,
) -> Result<Vec<(String, MatValue)>, MatError> {
    if bytes.len() < 128 {
        return Err(MatError::NotV5(format!(
            "{} bytes, shorter than the 128-byte header",
            bytes.len()
        )));
    }
    if bytes.starts_with(b"\x89HDF") || bytes.get(512..516) == Some(b"\x89HDF") {
        return Err(MatError::NotV5("this is a v7.3 (HDF5) file".into()));
    }
    let big = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        _ => return Err(MatError::NotV5("no endian indicator at byte 126".into())),
    };
    let mut out = Vec::new();
    let mut budget = max_inflated;
    let mut c = Cursor {
        bytes: &bytes[128..],
        pos: 0,
        base: 128,
        big_endian: big,
    };
    while c.remaining() >= 8 {
        let at = c.base + c.pos;
        let (ty, payload) = c.element()?;
        match ty {
            MI_MATRIX => out.push(parse_matrix(payload, at + 8, big, 0)?),
            MI_COMPRESSED => {
                let ratio_limit = payload.len().saturating_mul(MAX_INFLATE_RATIO);
                let limit = ratio_limit.min(budget);
                let mut inflated = Vec::new();
                flate2::read::ZlibDecoder::new(payload)
                    .take(limit as u64 + 1)
                    .read_to_end(&mut inflated)
                    .map_err(|e| MatError::Damaged {
                        offset: at,
                        what: format!("compressed element: {e}"),
                    })?;
                if inflated.len() > limit {
                    return Err(MatError::Damaged {
                        offset: at,
                        what: if limit == ratio_limit {
                            "compressed element inflates implausibly".into()
                        } else {
                            format!(
                                "compressed element inflates beyond the {max_inflated} bytes this file's variables can need"
                            )
                        },
                    });
                }
                budget -= inflated.len();
                let mut inner = Cursor {
                    bytes: &inflated,
                    pos: 0,
                    base: at,
                    big_endian: big,
                };
                while inner.remaining() >= 8 {
                    let (ty, payload) = inner.element()?;
                    if ty == MI_MATRIX {
                        out.push(parse_matrix(payload, at, big, 0)?);
                    }
                }
            }
            _ => {} // Other top-level elements carry nothing we need.
        }
    }
    Ok(out)
}

fn put_element(out: &mut Vec<u8>, ty: u32, data: &[u8]) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out.resize(out.len().div_ceil(8) * 8, 0);
}

fn matrix_bytes(name: &str, value: &MatValue) -> Vec<u8> {
    let mut body = Vec::new();
    let (class, dims): (u8, Vec<usize>) = match value {
        MatValue::Numeric { dims, .. } => (MX_DOUBLE, dims.clone()),
        MatValue::Struct(_) => (MX_STRUCT, vec![1, 1]),
        MatValue::Char(s) => (MX_CHAR, vec![1, s.chars().count()]),
        MatValue::Unsupported(_) => (MX_DOUBLE, vec![0, 0]),
    };
    let mut flags = Vec::new();
    flags.extend_from_slice(&(class as u32).to_le_bytes());
    flags.extend_from_slice(&0u32.to_le_bytes());
    put_element(&mut body, MI_UINT32, &flags);
    let dims_bytes: Vec<u8> = dims
        .iter()
        .flat_map(|&d| (d as i32).to_le_bytes())
        .collect();
    put_element(&mut body, MI_INT32, &dims_bytes);
    put_element(&mut body, MI_INT8, name.as_bytes());
    match value {
        MatValue::Numeric { data, .. } => {
            let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
            put_element(&mut body, MI_DOUBLE, &bytes);
        }
        MatValue::Struct(fields) => {
            let len = fields
                .iter()
                .map(|(n, _)| n.len() + 1)
                .max()
                .unwrap_or(1)
                .max(32)
                .div_ceil(8)
                * 8;
            put_element(&mut body, MI_INT32, &(len as i32).to_le_bytes());
            let mut names = Vec::new();
            for (n, _) in fields {
                let mut b = n.as_bytes().to_vec();
                b.resize(len, 0);
                names.extend_from_slice(&b);
            }
            put_element(&mut body, MI_INT8, &names);
            for (_, v) in fields {
                let sub = matrix_bytes("", v);
                body.extend_from_slice(&sub);
            }
        }
        MatValue::Char(s) => {
            let bytes: Vec<u8> = s.encode_utf16().flat_map(u16::to_le_bytes).collect();
            put_element(&mut body, MI_UINT16, &bytes);
        }
        MatValue::Unsupported(_) => put_element(&mut body, MI_DOUBLE, &[]),
    }
    let mut out = Vec::with_capacity(body.len() + 8);
    put_element(&mut out, MI_MATRIX, &body);
    out
}

/// Serialises top-level variables as an uncompressed little-endian MAT v5 file.
#[must_use]
pub fn write(vars: &[(String, MatValue)]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut text = b"MATLAB 5.0 MAT-file, written by svbrdf-inspector".to_vec();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0u8; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for (name, v) in vars {
        out.extend_from_slice(&matrix_bytes(name, v));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<(String, MatValue)> {
        vec![
            (
                "rot000".into(),
                MatValue::Struct(vec![
                    ("il01".into(), MatValue::row(vec![1.0, 2.0, 3.0])),
                    (
                        "inner".into(),
                        MatValue::Struct(vec![(
                            "x".into(),
                            MatValue::Numeric {
                                dims: vec![2, 2, 2],
                                data: (0..8).map(f64::from).collect(),
                            },
                        )]),
                    ),
                ]),
            ),
            ("angles".into(), MatValue::row(vec![-2.0, 4.0])),
            ("label".into(), MatValue::Char("hello".into())),
        ]
    }

    #[test]
    fn round_trip() {
        let vars = sample();
        let bytes = write(&vars);
        assert_eq!(parse(&bytes).unwrap(), vars);
    }

    #[test]
    fn every_truncation_is_an_error_or_a_prefix_never_a_panic() {
        let bytes = write(&sample());
        for n in 0..bytes.len() {
            let _ = parse(&bytes[..n]);
        }
        // Corrupt every byte in turn too.
        for i in 128..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0xa5;
            let _ = parse(&b);
        }
    }
}
