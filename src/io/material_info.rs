//! `matXXXX.txt`: `key: value` lines describing a material (docs/formats.md#scanner-layout).

use super::error::{FormatError, Result};
use std::fmt::Write as _;
use std::path::Path;

/// The description of a material.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialInfo {
    /// `name`.
    pub name: String,
    /// `fabric type`.
    pub fabric_type: String,
    /// `glossiness` (low, medium, high).
    pub glossiness: String,
    /// `Fresnel F0`, if given.
    pub fresnel_f0: Option<f32>,
    /// `pixel dimensions`: width, height in px.
    pub pixels: (usize, usize),
    /// `physical dimensions`: width, height in mm (the file says cm).
    pub size_mm: (f32, f32),
    /// Any other lines, kept in order.
    pub extra: Vec<(String, String)>,
}

fn pair(path: &Path, key: &str, value: &str, unit: &str) -> Result<(f64, f64)> {
    let bad = || {
        FormatError::invalid(
            path,
            format!("{key}: {value:?}, expected \"A {unit} x B {unit}\""),
        )
    };
    let (a, b) = value.split_once(" x ").ok_or_else(bad)?;
    let num = |s: &str| -> Result<f64> {
        let v: f64 = s
            .trim()
            .strip_suffix(unit)
            .ok_or_else(bad)?
            .trim()
            .parse()
            .map_err(|_| bad())?;
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(bad())
        }
    };
    Ok((num(a)?, num(b)?))
}

impl MaterialInfo {
    /// Parses the text of a `matXXXX.txt` file.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let mut info = Self {
            name: String::new(),
            fabric_type: String::new(),
            glossiness: String::new(),
            fresnel_f0: None,
            pixels: (0, 0),
            size_mm: (0.0, 0.0),
            extra: Vec::new(),
        };
        let (mut have_px, mut have_mm) = (false, false);
        for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
            let Some((k, v)) = line.split_once(':') else {
                return Err(FormatError::invalid(
                    path,
                    format!("line {line:?} is not \"key: value\""),
                ));
            };
            let (k, v) = (k.trim(), v.trim());
            match k {
                "name" => info.name = v.into(),
                "fabric type" => info.fabric_type = v.into(),
                "glossiness" => info.glossiness = v.into(),
                "Fresnel F0" => {
                    info.fresnel_f0 = Some(v.parse().map_err(|_| {
                        FormatError::invalid(path, format!("Fresnel F0: {v:?} is not a number"))
                    })?);
                }
                "pixel dimensions" => {
                    let (w, h) = pair(path, k, v, "px")?;
                    info.pixels = (w as usize, h as usize);
                    have_px = true;
                }
                "physical dimensions" => {
                    let (w, h) = pair(path, k, v, "cm")?;
                    info.size_mm = ((w * 10.0) as f32, (h * 10.0) as f32);
                    have_mm = true;
                }
                _ => info.extra.push((k.into(), v.into())),
            }
        }
        if !have_px || !have_mm {
            return Err(FormatError::invalid(
                path,
                "needs both \"pixel dimensions\" and \"physical dimensions\" lines",
            ));
        }
        Ok(info)
    }

    /// Reads a file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = super::bounded::read_text(path, super::bounded::TEXT_LIMIT)?;
        Self::parse(path, &text)
    }

    /// The file's text.
    #[must_use]
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "name: {}\nfabric type: {}\nglossiness: {}\n",
            self.name, self.fabric_type, self.glossiness
        );
        if let Some(f0) = self.fresnel_f0 {
            let _ = writeln!(s, "Fresnel F0: {f0:.4}");
        }
        let _ = writeln!(
            s,
            "pixel dimensions: {} px x {} px",
            self.pixels.0, self.pixels.1
        );
        let _ = writeln!(
            s,
            "physical dimensions: {:.2} cm x {:.2} cm",
            self.size_mm.0 / 10.0,
            self.size_mm.1 / 10.0
        );
        for (k, v) in &self.extra {
            let _ = writeln!(s, "{k}: {v}");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_published_form() {
        let t = "name: blue denim\nfabric type: woven\nglossiness: low\nFresnel F0: 0.04\npixel dimensions: 512 px x 512 px\nphysical dimensions: 3.50 cm x 3.49 cm\n";
        let i = MaterialInfo::parse(Path::new("mat0001.txt"), t).unwrap();
        assert_eq!(i.pixels, (512, 512));
        assert!((i.size_mm.0 - 35.0).abs() < 1e-4 && (i.size_mm.1 - 34.9).abs() < 1e-4);
        assert_eq!(
            MaterialInfo::parse(Path::new("x"), &i.to_text()).unwrap(),
            i
        );
        let e = MaterialInfo::parse(Path::new("mat0002.txt"), "pixel dimensions: 512 x 512\n")
            .unwrap_err();
        assert!(e.to_string().contains("mat0002.txt"), "{e}");
    }
}
