//! Figures off screen: egui's layout run without a window, then rasterised
//! on the CPU for PNG (vertex colours, the font atlas and image textures,
//! premultiplied alpha, clip rectangles) or serialised for SVG ([`super::svg`]).

use std::collections::HashMap;

/// An RGBA8 canvas.
struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[f32; 4]>,
}

fn sample(t: &egui::ColorImage, uv: egui::Pos2) -> [f32; 4] {
    let (w, h) = (t.size[0], t.size[1]);
    let x = ((uv.x * w as f32) as isize).clamp(0, w as isize - 1) as usize;
    let y = ((uv.y * h as f32) as isize).clamp(0, h as isize - 1) as usize;
    let c = t.pixels[y * w + x];
    [
        f32::from(c.r()) / 255.0,
        f32::from(c.g()) / 255.0,
        f32::from(c.b()) / 255.0,
        f32::from(c.a()) / 255.0,
    ]
}

impl Canvas {
    fn new(w: usize, h: usize, background: egui::Color32) -> Self {
        let b = [
            f32::from(background.r()) / 255.0,
            f32::from(background.g()) / 255.0,
            f32::from(background.b()) / 255.0,
            1.0,
        ];
        Self {
            w,
            h,
            px: vec![b; w * h],
        }
    }

    /// Rasterises one mesh (pixel coordinates) within `clip`.
    fn mesh(&mut self, mesh: &egui::Mesh, texture: Option<&egui::ColorImage>, clip: egui::Rect) {
        let x_lo = clip.min.x.max(0.0) as usize;
        let y_lo = clip.min.y.max(0.0) as usize;
        let x_hi = (clip.max.x.ceil() as usize).min(self.w);
        let y_hi = (clip.max.y.ceil() as usize).min(self.h);
        for tri in mesh.indices.chunks_exact(3) {
            let v = [
                &mesh.vertices[tri[0] as usize],
                &mesh.vertices[tri[1] as usize],
                &mesh.vertices[tri[2] as usize],
            ];
            let (p0, p1, p2) = (v[0].pos, v[1].pos, v[2].pos);
            let area = (p1.x - p0.x) * (p2.y - p0.y) - (p2.x - p0.x) * (p1.y - p0.y);
            if area.abs() < 1e-12 {
                continue;
            }
            let minx = (p0.x.min(p1.x).min(p2.x).floor().max(0.0) as usize).max(x_lo);
            let maxx = (p0.x.max(p1.x).max(p2.x).ceil() as usize).min(x_hi);
            let miny = (p0.y.min(p1.y).min(p2.y).floor().max(0.0) as usize).max(y_lo);
            let maxy = (p0.y.max(p1.y).max(p2.y).ceil() as usize).min(y_hi);
            for y in miny..maxy {
                for x in minx..maxx {
                    let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                    let w0 = ((p1.x - px) * (p2.y - py) - (p2.x - px) * (p1.y - py)) / area;
                    let w1 = ((p2.x - px) * (p0.y - py) - (p0.x - px) * (p2.y - py)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < -1e-4 || w1 < -1e-4 || w2 < -1e-4 {
                        continue;
                    }
                    let mut c = [0.0f32; 4];
                    for (k, vert) in v.iter().enumerate() {
                        let wk = [w0, w1, w2][k];
                        let col = vert.color;
                        c[0] += wk * f32::from(col.r()) / 255.0;
                        c[1] += wk * f32::from(col.g()) / 255.0;
                        c[2] += wk * f32::from(col.b()) / 255.0;
                        c[3] += wk * f32::from(col.a()) / 255.0;
                    }
                    if let Some(t) = texture {
                        let uv = egui::pos2(
                            w0 * v[0].uv.x + w1 * v[1].uv.x + w2 * v[2].uv.x,
                            w0 * v[0].uv.y + w1 * v[1].uv.y + w2 * v[2].uv.y,
                        );
                        let s = sample(t, uv);
                        for j in 0..4 {
                            c[j] *= s[j];
                        }
                    }
                    // Premultiplied alpha over.
                    let d = &mut self.px[y * self.w + x];
                    for j in 0..3 {
                        d[j] = c[j] + d[j] * (1.0 - c[3]);
                    }
                }
            }
        }
    }

    fn png(&self) -> Vec<u8> {
        let mut rgb = Vec::with_capacity(self.w * self.h * 3);
        for p in &self.px {
            rgb.extend(
                p[..3]
                    .iter()
                    .map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8),
            );
        }
        crate::io::output::png_bytes(self.w, self.h, &rgb)
    }
}

/// What a figure's layout produced: egui's shapes and the textures they use.
pub(super) struct Laid {
    pub(super) ctx: egui::Context,
    pub(super) shapes: Vec<egui::epaint::ClippedShape>,
    pub(super) textures: HashMap<egui::TextureId, egui::ColorImage>,
}

/// Lays out `build` in a `width` x `height` point window (light theme, 1
/// pixel per point), as often as the layout takes to settle.
pub(super) fn lay_out(width: u32, height: u32, mut build: impl FnMut(&mut egui::Ui)) -> Laid {
    let ctx = egui::Context::default();
    // Figures for papers: the light theme.
    ctx.set_visuals(egui::Visuals::light());
    let input = || egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(width as f32, height as f32),
        )),
        ..Default::default()
    };
    let mut textures: HashMap<egui::TextureId, egui::ColorImage> = HashMap::new();
    let mut last = None;
    // A few passes: layout settles (plots size themselves on the second).
    for _ in 0..3 {
        let mut out = ctx.run_ui(input(), |ui| {
            egui::CentralPanel::default().show(ui, |ui| build(ui));
        });
        for (id, deltas) in &out.textures_delta.set {
            for delta in deltas {
                let egui::ImageData::Color(img) = &delta.image;
                match delta.pos {
                    None => {
                        textures.insert(*id, (**img).clone());
                    }
                    Some([x0, y0]) => {
                        if let Some(t) = textures.get_mut(id) {
                            for y in 0..img.size[1] {
                                for x in 0..img.size[0] {
                                    let (tx, ty) = (x0 + x, y0 + y);
                                    if tx < t.size[0] && ty < t.size[1] {
                                        t.pixels[ty * t.size[0] + tx] =
                                            img.pixels[y * img.size[0] + x];
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // Applied above (the textures live in `textures`).
        out.textures_delta.clear();
        last = Some(out);
    }
    let out = last.expect("three passes ran");
    Laid {
        ctx,
        shapes: out.shapes,
        textures,
    }
}

/// Lays out `build` in a `width` x `height` point window (light theme, 1 pixel
/// per point) and rasterises it to PNG bytes.
#[must_use]
pub fn render_ui_png(width: u32, height: u32, build: impl FnMut(&mut egui::Ui)) -> Vec<u8> {
    let Laid {
        ctx,
        shapes,
        textures,
    } = lay_out(width, height, build);
    let prims = ctx.tessellate(shapes, 1.0);
    let mut canvas = Canvas::new(
        width as usize,
        height as usize,
        egui::Visuals::light().panel_fill,
    );
    for p in prims {
        if let egui::epaint::Primitive::Mesh(mesh) = &p.primitive {
            canvas.mesh(mesh, textures.get(&mesh.texture_id), p.clip_rect);
        }
    }
    canvas.png()
}
