//! The in-memory store of measurements: one f16 value per pixel and image, `-1`
//! for an invalid observation.
//!
//! Layout: the image is cut into 8 x 8 pixel tiles; each tile holds all images
//! one after another (`[tile][image][8 rows][8 cols]`). Both access patterns are
//! then cheap: a fitter takes a tile (all observations of 64 pixels, 62 KB for
//! 488 images, in one contiguous run that fits in L2) and the viewer extracts one
//! image by copying 64 contiguous values per tile. A pixel-interleaved layout
//! would make the viewer's image extraction stride over the whole stack; an
//! image-major layout would make every fitted pixel touch hundreds of pages.
//! Values stay f16 (2 bytes each); nothing here keeps an f32 copy.

use half::f16;

/// Tile edge in pixels.
pub const TILE: usize = 8;
const TILE_PIXELS: usize = TILE * TILE;

/// The value of an invalid observation.
pub const INVALID: f16 = f16::from_f32_const(-1.0);

/// True if a stored value is a usable observation (not negative such as `-1`, not
/// NaN or infinite). Works on the bits: no conversion to f32.
#[inline]
#[must_use]
pub fn is_valid(v: f16) -> bool {
    let b = v.to_bits();
    let non_negative = b & 0x8000 == 0 || b == 0x8000;
    let finite = b & 0x7c00 != 0x7c00;
    non_negative && finite
}

/// A stack of `images` single-channel f16 images of `width` x `height`.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationStack {
    width: usize,
    height: usize,
    images: usize,
    tiles_x: usize,
    tiles_y: usize,
    data: Vec<f16>,
}

impl ObservationStack {
    /// A stack with every observation invalid.
    #[must_use]
    pub fn new(width: usize, height: usize, images: usize) -> Self {
        let (tiles_x, tiles_y) = (width.div_ceil(TILE), height.div_ceil(TILE));
        Self {
            width,
            height,
            images,
            tiles_x,
            tiles_y,
            data: vec![INVALID; tiles_x * tiles_y * images * TILE_PIXELS],
        }
    }

    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of images.
    #[must_use]
    pub fn images(&self) -> usize {
        self.images
    }

    /// Tiles along x and y.
    #[must_use]
    pub fn tiles(&self) -> (usize, usize) {
        (self.tiles_x, self.tiles_y)
    }

    /// Bytes held.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.data.len() * 2
    }

    #[inline]
    fn offset(&self, image: usize, col: usize, row: usize) -> usize {
        let tile = (row / TILE) * self.tiles_x + col / TILE;
        ((tile * self.images + image) * TILE + row % TILE) * TILE + col % TILE
    }

    /// One value.
    #[inline]
    #[must_use]
    pub fn get(&self, image: usize, col: usize, row: usize) -> f16 {
        self.data[self.offset(image, col, row)]
    }

    /// Sets one value.
    #[inline]
    pub fn set(&mut self, image: usize, col: usize, row: usize, v: f16) {
        let o = self.offset(image, col, row);
        self.data[o] = v;
    }

    /// Stores a run of values of one image row starting at `col0`, mapping any
    /// non-finite or negative value to [`INVALID`].
    pub fn set_run(
        &mut self,
        image: usize,
        row: usize,
        col0: usize,
        values: impl IntoIterator<Item = f16>,
    ) {
        for (col, v) in (col0..self.width).zip(values) {
            let v = if is_valid(v) { v } else { INVALID };
            let o = self.offset(image, col, row);
            self.data[o] = v;
        }
    }

    /// Stores a run of f16 values of one image row starting at `col0` (the fast
    /// path of the loader: whole tile rows are copied at once), mapping invalid
    /// values to [`INVALID`].
    pub fn set_run_f16(&mut self, image: usize, row: usize, col0: usize, values: &[f16]) {
        let end = (col0 + values.len()).min(self.width);
        let mut col = col0;
        while col < end {
            let n = (TILE - col % TILE).min(end - col);
            let base = self.offset(image, col, row);
            let src = &values[col - col0..col - col0 + n];
            for (d, &v) in self.data[base..base + n].iter_mut().zip(src) {
                *d = if is_valid(v) { v } else { INVALID };
            }
            col += n;
        }
    }

    /// Copies image `image` into `out` (row-major, `width * height` f32 values):
    /// one band of tile rows per task on rayon's pool, each tile row converted
    /// as a slice (F16C where the CPU has it). Stepping through a full-size
    /// scan's observations in the window calls this once per step.
    pub fn image_into(&self, image: usize, out: &mut [f32]) {
        use half::slice::HalfFloatSliceExt as _;
        use rayon::prelude::*;
        assert_eq!(out.len(), self.width * self.height);
        let width = self.width;
        out.par_chunks_mut(TILE * width)
            .enumerate()
            .for_each(|(ty, band)| {
                let rows = band.len() / width;
                for tx in 0..self.tiles_x {
                    let base = ((ty * self.tiles_x + tx) * self.images + image) * TILE_PIXELS;
                    let block = &self.data[base..base + TILE_PIXELS];
                    let c0 = tx * TILE;
                    let cols = TILE.min(width - c0);
                    for r in 0..rows {
                        block[r * TILE..r * TILE + cols]
                            .convert_to_f32_slice(&mut band[r * width + c0..r * width + c0 + cols]);
                    }
                }
            });
    }

    /// Copies all observations of one pixel into `out` (`images` values).
    pub fn pixel_into(&self, col: usize, row: usize, out: &mut [f16]) {
        assert_eq!(out.len(), self.images);
        let base = self.offset(0, col, row);
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.data[base + k * TILE_PIXELS];
        }
    }

    /// The raw block of tile (`tx`, `ty`): `images` runs of 64 values, row-major
    /// within the tile. Pixels past the image edge hold [`INVALID`].
    #[must_use]
    pub fn tile(&self, tx: usize, ty: usize) -> &[f16] {
        let base = (ty * self.tiles_x + tx) * self.images * TILE_PIXELS;
        &self.data[base..base + self.images * TILE_PIXELS]
    }

    /// The raw blocks of tile rows `ty0 .. ty1` (every tile of each, in the
    /// layout of [`ObservationStack::tile`]): one contiguous slice, what the
    /// GPU encoder uploads per band.
    #[must_use]
    pub fn tile_rows(&self, ty0: usize, ty1: usize) -> &[f16] {
        let per_row = self.tiles_x * self.images * TILE_PIXELS;
        &self.data[ty0.min(self.tiles_y) * per_row..ty1.min(self.tiles_y) * per_row]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_pixel_and_tile_views_agree() {
        let (w, h, n) = (13, 10, 5);
        let mut s = ObservationStack::new(w, h, n);
        let value = |k: usize, c: usize, r: usize| (k * 1000 + r * 20 + c) as f32 * 0.01;
        for k in 0..n {
            for r in 0..h {
                s.set_run(k, r, 0, (0..w).map(|c| f16::from_f32(value(k, c, r))));
            }
        }
        let mut img = vec![0.0; w * h];
        s.image_into(3, &mut img);
        let mut px = vec![f16::ZERO; n];
        s.pixel_into(12, 9, &mut px);
        for (k, p) in px.iter().enumerate() {
            assert!((p.to_f32() - value(k, 12, 9)).abs() < 0.05);
        }
        for r in 0..h {
            for c in 0..w {
                assert!((img[r * w + c] - value(3, c, r)).abs() < 0.05);
            }
        }
        // The last tile's padding stays invalid.
        let t = s.tile(1, 1);
        assert_eq!(t.len(), n * 64);
        assert!(!is_valid(t[7 * 8 + 7]));
    }

    #[test]
    fn fast_run_matches_the_general_one() {
        let (w, h) = (21, 3);
        let mut a = ObservationStack::new(w, h, 2);
        let mut b = ObservationStack::new(w, h, 2);
        let vals: Vec<f16> = (0..w)
            .map(|c| f16::from_f32(if c == 4 { -1.0 } else { c as f32 * 0.1 }))
            .collect();
        for col0 in [0, 3, 9] {
            a.set_run(1, 2, col0, vals[..w - col0].iter().copied());
            b.set_run_f16(1, 2, col0, &vals[..w - col0]);
        }
        assert_eq!(a, b);
        assert!(
            is_valid(f16::from_f32(-0.0)) && is_valid(f16::ZERO) && !is_valid(f16::NEG_INFINITY)
        );
    }

    #[test]
    fn negative_and_nan_become_invalid() {
        let mut s = ObservationStack::new(4, 1, 1);
        s.set_run(
            0,
            0,
            0,
            [
                f16::from_f32(0.5),
                f16::from_f32(-1.0),
                f16::NAN,
                f16::INFINITY,
            ],
        );
        assert!(is_valid(s.get(0, 0, 0)));
        assert!(
            !is_valid(s.get(0, 1, 0)) && !is_valid(s.get(0, 2, 0)) && !is_valid(s.get(0, 3, 0))
        );
    }
}
