//! Held-out observations: point-lit images a fit never sees, chosen by a
//! deterministic rule, so that a fit can be judged by how well it *predicts*
//! images it was not fitted to, not only by how well it explains its inputs.
//!
//! The unit held out is a whole image: a grey (pan) image, or a colour (poly)
//! image with its three channels together, or one image of a directional
//! capture. Images are numbered in file order: the pan images first, then the
//! colour images (the order of [`crate::io::images::observations`]).
//!
//! Rules (`fit --hold-out RULE`):
//!
//! | rule | holds out |
//! |---|---|
//! | `every:N` | the N-th, 2N-th, ... image (N >= 2) |
//! | `leds:1,9,17` | every image lit by these LEDs (`ilNNN`; a capture's 1-based image numbers) |
//! | `camera:cv04` (or `camera:4`) | every image of that camera |
//! | `rotation:090` (or `rotation:90`) | every image at that turntable rotation |
//! | `random:FRACTION:SEED` | round(FRACTION x images) images, chosen by a seeded hash |
//!
//! A rule is applied to the fit's own copy of the measurements by marking the
//! held-out images invalid, exactly as masked samples are: every stage of both
//! fits (the reference optimiser, the network's encoder on the CPU or the GPU,
//! the refinement) then skips them with no code of its own. The held-out image
//! names are recorded in `fit.json` (`producer.settings.hold_out`), where
//! `eval` and the window read which observations a fit never saw.

use crate::io::directional::DirectionalCapture;
use crate::io::error::{FormatError, Result};
use crate::io::image_name::{ImageName, Light};
use crate::io::observations::{INVALID, ObservationStack};
use crate::io::ubofab::Material;
use std::fmt;
use std::path::Path;

/// A rule choosing the images a fit never sees.
#[derive(Clone, Debug, PartialEq)]
pub enum HoldOutRule {
    /// Every N-th image in file order (N >= 2).
    Every(usize),
    /// The images lit by these LEDs (a capture: these 1-based image numbers).
    Leds(Vec<u16>),
    /// The images of this camera.
    Camera(u16),
    /// The images at this turntable rotation, degrees.
    Rotation(u16),
    /// round(fraction x images) images chosen by a hash of the seed.
    Random {
        /// In (0, 1).
        fraction: f64,
        /// The seed.
        seed: u64,
    },
}

/// The forms a rule may take, for messages.
pub const RULE_FORMS: &str = "every:N (N >= 2), leds:1,9,17, camera:cv04, rotation:090 or random:FRACTION:SEED (FRACTION in (0, 1))";

impl std::str::FromStr for HoldOutRule {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = |why: &str| format!("hold-out rule {s:?}: {why}; expected {RULE_FORMS}");
        let (kind, arg) = s.split_once(':').ok_or_else(|| bad("no ':'"))?;
        let number = |t: &str, what: &str| -> std::result::Result<u64, String> {
            t.trim()
                .parse::<u64>()
                .map_err(|_| bad(&format!("{t:?} is not a whole number ({what})")))
        };
        match kind.trim() {
            "every" => {
                let n = number(arg, "N")?;
                if n < 2 {
                    return Err(bad(
                        "every:1 (or 0) holds out every image and leaves nothing to fit",
                    ));
                }
                Ok(Self::Every(
                    usize::try_from(n).map_err(|_| bad("N too large"))?,
                ))
            }
            "leds" => {
                let mut leds = Vec::new();
                for t in arg.split(',') {
                    let t = t.trim().trim_start_matches("il");
                    let n = number(t, "an LED number")?;
                    let n = u16::try_from(n)
                        .ok()
                        .filter(|&n| n > 0)
                        .ok_or_else(|| bad(&format!("LED {n} out of range (1-65535)")))?;
                    if !leds.contains(&n) {
                        leds.push(n);
                    }
                }
                Ok(Self::Leds(leds))
            }
            "camera" => {
                let t = arg.trim().trim_start_matches("cv");
                let n = number(t, "a camera number")?;
                u16::try_from(n)
                    .ok()
                    .filter(|&n| n > 0)
                    .map(Self::Camera)
                    .ok_or_else(|| bad(&format!("camera {n} out of range")))
            }
            "rotation" => {
                let t = arg.trim().trim_start_matches("rot");
                let n = number(t, "degrees")?;
                u16::try_from(n)
                    .ok()
                    .filter(|&n| n < 360)
                    .map(Self::Rotation)
                    .ok_or_else(|| bad(&format!("rotation {n} out of range (0-359)")))
            }
            "random" => {
                let (f, seed) = arg
                    .split_once(':')
                    .ok_or_else(|| bad("random needs FRACTION:SEED"))?;
                let fraction: f64 = f
                    .trim()
                    .parse()
                    .map_err(|_| bad(&format!("{f:?} is not a number")))?;
                if !(fraction > 0.0 && fraction < 1.0) {
                    return Err(bad("FRACTION must lie strictly between 0 and 1"));
                }
                Ok(Self::Random {
                    fraction,
                    seed: number(seed, "SEED")?,
                })
            }
            other => Err(bad(&format!("unknown kind {other:?}"))),
        }
    }
}

impl fmt::Display for HoldOutRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Every(n) => write!(f, "every:{n}"),
            Self::Leds(l) => {
                let l: Vec<String> = l.iter().map(ToString::to_string).collect();
                write!(f, "leds:{}", l.join(","))
            }
            Self::Camera(c) => write!(f, "camera:cv{c:02}"),
            Self::Rotation(r) => write!(f, "rotation:{r:03}"),
            Self::Random { fraction, seed } => write!(f, "random:{fraction}:{seed}"),
        }
    }
}

pub use crate::io::maps_folder::HeldOut;

/// One image a rule may choose: its name and, for the scanner, what it is.
struct Candidate {
    name: String,
    led: Option<u16>,
    camera: Option<u16>,
    rotation: Option<u16>,
}

fn scanner_candidate(n: &ImageName) -> Candidate {
    let whole = ImageName { colour: None, ..*n };
    Candidate {
        name: whole.to_string(),
        led: match n.light {
            Light::Led(l) => Some(l),
            Light::Lls { .. } => None,
        },
        camera: Some(n.camera),
        rotation: Some(n.rotation_deg),
    }
}

/// "`what` here: 1, 2, 4": the distinct `values`, sorted (for errors that
/// name what exists).
fn listed(mut values: Vec<u16>, what: &str) -> String {
    values.sort_unstable();
    values.dedup();
    let v: Vec<String> = values.iter().map(ToString::to_string).collect();
    format!("{what} here: {}", v.join(", "))
}

/// Which of `images` the rule chooses; an error (naming `dir`) where the rule
/// names what does not exist or would leave nothing to fit.
fn choose(dir: &Path, rule: &HoldOutRule, images: &[Candidate]) -> Result<Vec<bool>> {
    let n = images.len();
    let chosen: Vec<bool> = match rule {
        HoldOutRule::Every(k) => (0..n).map(|i| (i + 1) % k == 0).collect(),
        HoldOutRule::Leds(leds) => {
            let have: Vec<u16> = images.iter().filter_map(|c| c.led).collect();
            if let Some(missing) = leds.iter().find(|l| !have.contains(l)) {
                return Err(FormatError::invalid(
                    dir,
                    format!(
                        "hold-out rule {rule}: no image is lit by LED {missing}; {}",
                        listed(have, "LEDs")
                    ),
                ));
            }
            images
                .iter()
                .map(|c| c.led.is_some_and(|l| leds.contains(&l)))
                .collect()
        }
        HoldOutRule::Camera(cam) => by_place(dir, rule, images, |c| c.camera, *cam, "camera")?,
        HoldOutRule::Rotation(rot) => {
            by_place(dir, rule, images, |c| c.rotation, *rot, "rotation")?
        }
        HoldOutRule::Random { fraction, seed } => {
            let k = ((fraction * n as f64).round() as usize).min(n);
            let mut order: Vec<(u64, usize)> = (0..n)
                .map(|i| {
                    (
                        crate::sim::rng::mix(seed ^ crate::sim::rng::mix(i as u64 + 1)),
                        i,
                    )
                })
                .collect();
            order.sort_unstable();
            let mut chosen = vec![false; n];
            for &(_, i) in order.iter().take(k) {
                chosen[i] = true;
            }
            chosen
        }
    };
    let held = chosen.iter().filter(|&&c| c).count();
    if held == 0 {
        return Err(FormatError::invalid(
            dir,
            format!("hold-out rule {rule} holds out none of the {n} point-lit images"),
        ));
    }
    if held == n {
        return Err(FormatError::invalid(
            dir,
            format!(
                "hold-out rule {rule} holds out all {n} point-lit images; nothing would be left to fit"
            ),
        ));
    }
    Ok(chosen)
}

/// The images whose camera or rotation (`of`) is `want`; an error listing
/// what there is where none is, and for a capture (which has neither).
fn by_place(
    dir: &Path,
    rule: &HoldOutRule,
    images: &[Candidate],
    of: impl Fn(&Candidate) -> Option<u16>,
    want: u16,
    what: &str,
) -> Result<Vec<bool>> {
    let have: Vec<u16> = images.iter().filter_map(&of).collect();
    if have.is_empty() {
        return Err(FormatError::invalid(
            dir,
            format!(
                "hold-out rule {rule}: a directional capture has no {what} to choose by; use every:, leds: or random:"
            ),
        ));
    }
    if !have.contains(&want) {
        return Err(FormatError::invalid(
            dir,
            format!(
                "hold-out rule {rule}: no image of {what} {want}; {}",
                listed(have, &format!("{what}s"))
            ),
        ));
    }
    Ok(images.iter().map(|c| of(c) == Some(want)).collect())
}

fn record(rule: &HoldOutRule, images: &[Candidate], chosen: &[bool]) -> HeldOut {
    HeldOut {
        rule: rule.to_string(),
        images: images
            .iter()
            .zip(chosen)
            .filter(|(_, c)| **c)
            .map(|(c, _)| c.name.clone())
            .collect(),
        of: images.len(),
    }
}

/// Marks every value of `image` in `stack` invalid.
fn invalidate(stack: &mut ObservationStack, image: usize) {
    let (w, h) = (stack.width(), stack.height());
    for row in 0..h {
        stack.set_run(image, row, 0, std::iter::repeat_n(INVALID, w));
    }
}

impl HeldOut {
    /// Applies `rule` to a scanner material (the fit's own copy): the chosen
    /// pan and colour images become invalid. Returns what was held out.
    pub fn apply_to_material(material: &mut Material, rule: &HoldOutRule) -> Result<Self> {
        let pan = material.pan_names.len();
        let images: Vec<Candidate> = material
            .pan_names
            .iter()
            .chain(&material.poly_names)
            .map(scanner_candidate)
            .collect();
        let chosen = choose(&material.files.dir, rule, &images)?;
        for (k, _) in chosen.iter().enumerate().filter(|(_, c)| **c) {
            // Its clipped samples (lower bounds) go too.
            if k < pan {
                invalidate(&mut material.pan, k);
                material.pan_clipped.forget_image(k);
            } else {
                for c in 0..3 {
                    invalidate(&mut material.poly, 3 * (k - pan) + c);
                    material.poly_clipped.forget_image(3 * (k - pan) + c);
                }
            }
        }
        Ok(record(rule, &images, &chosen))
    }

    /// Applies `rule` to a directional capture (its images numbered from 1 as
    /// its "LEDs"; no camera or rotation rules).
    pub fn apply_to_capture(capture: &mut DirectionalCapture, rule: &HoldOutRule) -> Result<Self> {
        let images: Vec<Candidate> = capture
            .image_names
            .iter()
            .enumerate()
            .map(|(k, name)| Candidate {
                name: name.clone(),
                led: u16::try_from(k + 1).ok(),
                camera: None,
                rotation: None,
            })
            .collect();
        let chosen = choose(&capture.dir, rule, &images)?;
        for (k, _) in chosen.iter().enumerate().filter(|(_, c)| **c) {
            for c in 0..3 {
                invalidate(&mut capture.rgb, 3 * k + c);
                capture.rgb_clipped.forget_image(3 * k + c);
            }
        }
        Ok(record(rule, &images, &chosen))
    }

    /// Per point-lit observation of `material` ([`crate::io::images::observations`],
    /// colour channels separately): whether this fit held it out.
    #[must_use]
    pub fn observation_mask(&self, material: &Material) -> Vec<bool> {
        let names: std::collections::HashSet<&str> =
            self.images.iter().map(String::as_str).collect();
        crate::io::images::observations(material)
            .iter()
            .map(|o| {
                let whole = ImageName {
                    colour: None,
                    ..o.name
                };
                names.contains(whole.to_string().as_str())
            })
            .collect()
    }
}

/// The hold-out recorded in a fit folder's `fit.json`, if any (none for a fit
/// made without one, an AxF file, or an unreadable record).
#[must_use]
pub fn recorded(fit_dir: &Path) -> Option<HeldOut> {
    let json = crate::io::maps_folder::read_fit_json(fit_dir).ok()?;
    json.producer.hold_out()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidates(n: usize) -> Vec<Candidate> {
        (0..n)
            .map(|k| Candidate {
                name: format!("img{k}"),
                led: Some((k % 4 + 1) as u16),
                camera: Some((k / 4 % 2 + 1) as u16),
                rotation: Some(0),
            })
            .collect()
    }

    #[test]
    fn rules_parse_print_and_choose() {
        let dir = Path::new("/set/mat");
        let rule: HoldOutRule = "every:4".parse().unwrap();
        assert_eq!(rule.to_string(), "every:4");
        let c = choose(dir, &rule, &candidates(8)).unwrap();
        assert_eq!(c, [false, false, false, true, false, false, false, true]);
        let rule: HoldOutRule = "leds:il002, 4".parse().unwrap();
        assert_eq!(rule, HoldOutRule::Leds(vec![2, 4]));
        let c = choose(dir, &rule, &candidates(8)).unwrap();
        assert_eq!(c.iter().filter(|&&x| x).count(), 4);
        let rule: HoldOutRule = "camera:cv02".parse().unwrap();
        assert_eq!(rule.to_string(), "camera:cv02");
        let c = choose(dir, &rule, &candidates(8)).unwrap();
        assert_eq!(c, [false, false, false, false, true, true, true, true]);
        let rule: HoldOutRule = "random:0.25:7".parse().unwrap();
        let a = choose(dir, &rule, &candidates(40)).unwrap();
        assert_eq!(a.iter().filter(|&&x| x).count(), 10);
        assert_eq!(a, choose(dir, &rule, &candidates(40)).unwrap());
        let other: HoldOutRule = "random:0.25:8".parse().unwrap();
        assert_ne!(a, choose(dir, &other, &candidates(40)).unwrap());
    }

    #[test]
    fn bad_rules_name_what_exists() {
        let dir = Path::new("/set/mat");
        for bad in [
            "every:1",
            "every:x",
            "leds:",
            "random:1.5:1",
            "random:0.5",
            "nope:3",
            "x",
        ] {
            let e = bad.parse::<HoldOutRule>().unwrap_err();
            assert!(e.contains("expected every:N"), "{bad}: {e}");
        }
        let e = choose(dir, &"leds:9".parse().unwrap(), &candidates(8))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("LED 9") && e.contains("LEDs here: 1, 2, 3, 4"),
            "{e}"
        );
        let e = choose(dir, &"camera:7".parse().unwrap(), &candidates(8))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cameras here: 1, 2"), "{e}");
        // All images lit by the chosen LEDs: nothing left.
        let e = choose(dir, &"leds:1,2,3,4".parse().unwrap(), &candidates(8))
            .unwrap_err()
            .to_string();
        assert!(e.contains("all 8"), "{e}");
        let e = choose(dir, &"every:9".parse().unwrap(), &candidates(8))
            .unwrap_err()
            .to_string();
        assert!(e.contains("none of the 8"), "{e}");
    }
}
