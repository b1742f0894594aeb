//! Samples that clipped at the sensor (docs/formats.md#clipped-samples). A
//! clipped sample is no measurement: its stack holds it as invalid (`-1`), so
//! every comparison, plot and the network's input skip it as before. It is
//! information all the same, a lower bound (the truth is at least the clip
//! level), and the fits read it from here as a one-sided residual.
//!
//! One bit per image and pixel, allocated when the first sample clips (a
//! file with the `clipLevel` attribute, a PNG capture whose highlights
//! saturate): a vendor file or a capture that never clips costs nothing.

use super::observations::{INVALID, ObservationStack, is_valid};
use half::f16;

/// The clipped samples of one stack, with each image's clip level.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ClippedSamples {
    width: usize,
    pixels: usize,
    /// Per image: the value a clipped sample is at least (`INFINITY`: never clips).
    levels: Vec<f32>,
    bits: Vec<u64>,
    count: usize,
}

impl ClippedSamples {
    /// No clipped samples (a stack that cannot clip).
    #[must_use]
    pub fn none() -> Self {
        Self::default()
    }

    /// Room for `images` images of `width` x `height`, none clipped yet.
    #[must_use]
    pub fn new(width: usize, height: usize, images: usize) -> Self {
        let pixels = width * height;
        Self {
            width,
            pixels,
            levels: vec![f32::INFINITY; images],
            bits: Vec::new(),
            count: 0,
        }
    }

    /// Moves every valid sample of `stack` at or above `level` here: the
    /// stack then holds it as invalid, and this as a lower bound of `level`
    /// (the file's `clipLevel`, every image of it).
    pub fn take_from(stack: &mut ObservationStack, level: f32) -> Self {
        let mut out = Self::new(stack.width(), stack.height(), stack.images());
        out.levels.fill(f16::from_f32(level).to_f32());
        invalidate_clipped(stack, level, |image, col, row| out.mark(image, col, row));
        out
    }

    /// Sets image `image`'s clip level.
    pub fn set_level(&mut self, image: usize, level: f32) {
        if let Some(l) = self.levels.get_mut(image) {
            *l = level;
        }
    }

    /// Marks one sample clipped (at its image's level).
    pub fn mark(&mut self, image: usize, col: usize, row: usize) {
        if self.bits.is_empty() {
            self.bits = vec![0; (self.pixels * self.levels.len()).div_ceil(64)];
        }
        let bit = image * self.pixels + row * self.width + col;
        if let Some(word) = self.bits.get_mut(bit / 64) {
            let mask = 1u64 << (bit % 64);
            if *word & mask == 0 {
                *word |= mask;
                self.count += 1;
            }
        }
    }

    /// Forgets every clipped sample of image `image` (held out of a fit: it
    /// must not see them either).
    pub fn forget_image(&mut self, image: usize) {
        if self.count == 0 || image >= self.levels.len() {
            return;
        }
        for bit in image * self.pixels..(image + 1) * self.pixels {
            let mask = 1u64 << (bit % 64);
            if let Some(word) = self.bits.get_mut(bit / 64)
                && *word & mask != 0
            {
                *word &= !mask;
                self.count -= 1;
            }
        }
    }

    /// The clip level of image `image` at (`col`, `row`) where that sample
    /// clipped: the value the truth is at least.
    #[inline]
    #[must_use]
    pub fn level(&self, image: usize, col: usize, row: usize) -> Option<f32> {
        if self.count == 0 {
            return None;
        }
        let bit = image * self.pixels + row * self.width + col;
        let word = *self.bits.get(bit / 64)?;
        (word >> (bit % 64) & 1 == 1).then(|| self.levels[image])
    }

    /// How many samples clipped.
    #[must_use]
    pub fn count(&self) -> usize {
        self.count
    }

    /// Bytes held.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.bits.len() * 8 + self.levels.len() * 4
    }
}

/// Makes every valid sample of `stack` at or above `level` (compared in half
/// float) invalid, telling `clipped(image, col, row)` of each: a stack no fit
/// reads (the LLS images) drops them without keeping their bounds.
pub fn invalidate_clipped(
    stack: &mut ObservationStack,
    level: f32,
    mut clipped: impl FnMut(usize, usize, usize),
) {
    let at = f16::from_f32(level);
    for image in 0..stack.images() {
        for row in 0..stack.height() {
            for col in 0..stack.width() {
                let v = stack.get(image, col, row);
                if is_valid(v) && v >= at {
                    stack.set(image, col, row, INVALID);
                    clipped(image, col, row);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_at_the_level_move_out_of_the_stack() {
        let mut s = ObservationStack::new(10, 9, 3);
        for image in 0..3 {
            for row in 0..9 {
                let run: Vec<f32> = (0..10).map(|c| 0.1 * (c + row + image) as f32).collect();
                s.set_run(image, row, 0, run.into_iter().map(f16::from_f32));
            }
        }
        s.set(1, 2, 3, INVALID);
        let c = ClippedSamples::take_from(&mut s, 1.5);
        let mut expected = 0;
        for image in 0..3 {
            for row in 0..9 {
                for col in 0..10 {
                    let v = 0.1 * (col + row + image) as f32;
                    let clipped =
                        (image, col, row) != (1, 2, 3) && f16::from_f32(v) >= f16::from_f32(1.5);
                    expected += usize::from(clipped);
                    assert_eq!(
                        c.level(image, col, row).is_some(),
                        clipped,
                        "{image} {col} {row}"
                    );
                    if clipped {
                        assert_eq!(c.level(image, col, row), Some(1.5));
                        assert!(!is_valid(s.get(image, col, row)));
                    }
                }
            }
        }
        assert!(expected > 0 && c.count() == expected);
        let mut c = c;
        let in_image_2 = (0..9)
            .flat_map(|r| (0..10).map(move |col| (col, r)))
            .filter(|&(col, r)| c.level(2, col, r).is_some())
            .count();
        c.forget_image(2);
        assert_eq!(c.count(), expected - in_image_2);
        assert!((0..10).all(|col| c.level(2, col, 8).is_none()));
        assert_eq!(ClippedSamples::none().level(0, 0, 0), None);
    }
}
