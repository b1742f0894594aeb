//! Display maths shared by the CPU and the GPU paths: the inferno colour map
//! (the WGSL twin is in `shaders/panel.wgsl`'s tone section) and the panel
//! view's geometry (which uv region a panel shows, which pixel is under a point).

/// The colour map of heat maps and false colour (the twin of `inferno` in
/// `shaders/panel.wgsl`), t in [0, 1], as linear-free display values in [0, 1].
#[must_use]
pub fn inferno(t: f32) -> [f32; 3] {
    const C: [[f32; 3]; 7] = [
        [0.000_218_940_37, 0.001_651_004_6, -0.019_480_898],
        [0.106_513_42, 0.563_956_44, 3.932_712_4],
        [11.602_493, -3.972_854, -15.942_394],
        [-41.703_995, 17.436_4, 44.354_145],
        [77.162_94, -33.402_36, -81.807_31],
        [-71.319_43, 32.626_064, 73.209_52],
        [25.131_126, -12.242_669, -23.070_325],
    ];
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut v = C[6][c];
        for k in (0..6).rev() {
            v = C[k][c] + t * v;
        }
        *o = v.clamp(0.0, 1.0);
    }
    out
}

/// [`inferno`] as 8-bit sRGB-encoded colour.
#[must_use]
pub fn inferno8(t: f32) -> [u8; 3] {
    inferno(t).map(|c| (c * 255.0 + 0.5) as u8)
}

/// The uv region a panel of `panel` points shows of a `width` x `height`
/// image, centred at uv `centre` with `zoom` times the fitting scale: the
/// view of [`PanelSpec`].
#[must_use]
pub fn view_rect(
    panel: (f32, f32),
    width: usize,
    height: usize,
    centre: (f32, f32),
    zoom: f32,
) -> [f32; 4] {
    let fit = (panel.0 / width as f32).min(panel.1 / height as f32);
    let scale = fit * zoom.max(1e-3);
    let ext_x = panel.0 / (scale * width as f32);
    let ext_y = panel.1 / (scale * height as f32);
    [centre.0 - 0.5 * ext_x, centre.1 - 0.5 * ext_y, ext_x, ext_y]
}

/// Where the centre of pixel (`col`, `row`) is in a panel showing `view`, as a
/// fraction of the panel's width and height ([`pixel_at`] backwards); `None`
/// for a pixel outside the material.
#[must_use]
pub fn screen_of_pixel(
    view: [f32; 4],
    (col, row): (usize, usize),
    width: usize,
    height: usize,
) -> Option<(f32, f32)> {
    if col >= width || row >= height || view[2] == 0.0 || view[3] == 0.0 {
        return None;
    }
    let u = (col as f32 + 0.5) / width as f32;
    let v = (row as f32 + 0.5) / height as f32;
    Some(((u - view[0]) / view[2], (v - view[1]) / view[3]))
}

/// The image pixel under a point at `frag` (in [0, 1] over the panel) for the
/// view `view`, if it is inside the image.
#[must_use]
pub fn pixel_at(
    view: [f32; 4],
    frag: (f32, f32),
    width: usize,
    height: usize,
) -> Option<(usize, usize)> {
    let u = view[0] + frag.0 * view[2];
    let v = view[1] + frag.1 * view[3];
    if !(0.0..1.0).contains(&u) || !(0.0..1.0).contains(&v) {
        return None;
    }
    Some((
        ((u * width as f32) as usize).min(width - 1),
        ((v * height as f32) as usize).min(height - 1),
    ))
}
