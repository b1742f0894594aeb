//! Figures as SVG: egui's shapes of the same layout as the PNG, serialised
//! with the `svg` crate. Text stays text (`<text>`, searchable, in the font
//! size egui laid it out with), lines and markers stay vectors, images (the
//! Figure 3 crops) are embedded PNGs; each shape keeps egui's clip rectangle.

use super::render::{Laid, lay_out};
use base64::Engine as _;
use egui::epaint::{ClippedShape, ColorMode, Shape};
use egui::{Color32, Pos2, Rect};
use std::collections::HashMap;
use svg::Document;
use svg::node::element::{
    Circle, ClipPath, Definitions, Group, Image, Line, Polygon, Polyline, Rectangle, Text,
};

/// `rgb(...)` and the opacity of a colour (egui's are premultiplied).
fn paint(c: Color32) -> (String, f32) {
    let a = c.a();
    if a == 0 {
        return ("none".into(), 0.0);
    }
    let un = |v: u8| ((f32::from(v) * 255.0 / f32::from(a)).round() as u32).min(255);
    (
        format!("rgb({},{},{})", un(c.r()), un(c.g()), un(c.b())),
        f32::from(a) / 255.0,
    )
}

/// Sets `node`'s fill and stroke from egui's colours (and opacities).
fn painted<N: svg::Node>(mut node: N, fill: Color32, stroke: Color32, width: f32) -> N {
    let (f, fo) = paint(fill);
    let (sc, so) = paint(stroke);
    node.assign("fill", f);
    node.assign("fill-opacity", fo);
    node.assign("stroke", sc);
    node.assign("stroke-opacity", so);
    node.assign("stroke-width", width);
    node
}

fn points(ps: &[Pos2]) -> String {
    ps.iter()
        .map(|p| format!("{:.2},{:.2}", p.x, p.y))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Serialises shapes into groups, one per clip rectangle.
struct Writer<'a> {
    textures: &'a HashMap<egui::TextureId, egui::ColorImage>,
    defs: Definitions,
    clips: Vec<Rect>,
    body: Group,
}

impl Writer<'_> {
    fn clip_id(&mut self, r: Rect) -> String {
        let k = if let Some(k) = self.clips.iter().position(|c| *c == r) {
            k
        } else {
            self.clips.push(r);
            let k = self.clips.len() - 1;
            self.defs = std::mem::take(&mut self.defs).add(
                ClipPath::new().set("id", format!("clip{k}")).add(
                    Rectangle::new()
                        .set("x", r.min.x)
                        .set("y", r.min.y)
                        .set("width", r.width())
                        .set("height", r.height()),
                ),
            );
            k
        };
        format!("url(#clip{k})")
    }

    fn add(&mut self, clip: Rect, node: impl Into<Box<dyn svg::Node>>) {
        let id = self.clip_id(clip);
        let g = Group::new().set("clip-path", id).add(node.into());
        self.body = std::mem::take(&mut self.body).add(g);
    }

    fn shape(&mut self, clip: Rect, shape: &Shape) {
        match shape {
            Shape::Vec(v) => {
                for s in v {
                    self.shape(clip, s);
                }
            }
            Shape::Rect(r) if r.brush.is_some() => {
                if let Some(b) = &r.brush {
                    self.texture(clip, b.fill_texture_id, r.rect);
                }
            }
            Shape::Rect(r) => {
                let node = Rectangle::new()
                    .set("x", r.rect.min.x)
                    .set("y", r.rect.min.y)
                    .set("width", r.rect.width())
                    .set("height", r.rect.height())
                    .set("rx", f32::from(r.corner_radius.nw));
                self.add(clip, painted(node, r.fill, r.stroke.color, r.stroke.width));
            }
            Shape::Circle(c) => {
                let node = Circle::new()
                    .set("cx", c.center.x)
                    .set("cy", c.center.y)
                    .set("r", c.radius);
                self.add(clip, painted(node, c.fill, c.stroke.color, c.stroke.width));
            }
            Shape::LineSegment { points: p, stroke } => {
                let node = Line::new()
                    .set("x1", p[0].x)
                    .set("y1", p[0].y)
                    .set("x2", p[1].x)
                    .set("y2", p[1].y);
                self.add(
                    clip,
                    painted(node, Color32::TRANSPARENT, stroke.color, stroke.width),
                );
            }
            Shape::Path(path) => {
                let stroke = match &path.stroke.color {
                    ColorMode::Solid(c) => *c,
                    ColorMode::UV(_) => Color32::GRAY,
                };
                let pts = points(&path.points);
                let w = path.stroke.width;
                if path.closed {
                    let node = Polygon::new().set("points", pts);
                    self.add(clip, painted(node, path.fill, stroke, w));
                } else {
                    let node = Polyline::new()
                        .set("points", pts)
                        .set("stroke-linejoin", "round");
                    self.add(clip, painted(node, Color32::TRANSPARENT, stroke, w));
                }
            }
            Shape::Text(t) => self.text(clip, t),
            Shape::Mesh(mesh) => self.image(clip, mesh),
            // Figures draw none of these; a tessellated fallback is not worth it.
            _ => {}
        }
    }

    fn text(&mut self, clip: Rect, t: &egui::epaint::TextShape) {
        let size = t
            .galley
            .job
            .sections
            .first()
            .map_or(12.0, |s| s.format.font_id.size);
        for placed in &t.galley.rows {
            let row = &placed.row;
            let Some(first) = row.glyphs.first() else {
                continue;
            };
            let text = row.text();
            if text.trim().is_empty() {
                continue;
            }
            // Sections without a colour of their own are laid out with
            // egui's placeholder and painted in the shape's fallback colour.
            let colour = t
                .override_text_color
                .or_else(|| row.visuals.mesh.vertices.first().map(|v| v.color))
                .filter(|c| *c != Color32::PLACEHOLDER)
                .unwrap_or(t.fallback_color);
            let (fill, o) = paint(colour);
            let width: f32 = row.glyphs.iter().map(|g| g.advance_width).sum();
            // Laid out unrotated, then turned about the shape's position (the
            // y axis label).
            let mut node = Text::new(text)
                .set("x", t.pos.x + placed.pos.x + first.pos.x)
                .set("y", t.pos.y + placed.pos.y + first.pos.y)
                .set("font-family", "Ubuntu, 'Helvetica Neue', Arial, sans-serif")
                .set("font-size", size)
                .set("textLength", width)
                .set("lengthAdjust", "spacingAndGlyphs")
                .set("fill", fill)
                .set("fill-opacity", o);
            if t.angle != 0.0 {
                node = node.set(
                    "transform",
                    format!(
                        "rotate({:.3} {:.2} {:.2})",
                        t.angle.to_degrees(),
                        t.pos.x,
                        t.pos.y
                    ),
                );
            }
            self.add(clip, node);
        }
    }

    /// An image drawn as a textured mesh: embedded as a PNG over its bounds.
    fn image(&mut self, clip: Rect, mesh: &egui::Mesh) {
        if mesh.texture_id == egui::TextureId::default() || mesh.vertices.is_empty() {
            return;
        }
        let mut bounds = Rect::NOTHING;
        for v in &mesh.vertices {
            bounds.extend_with(v.pos);
        }
        self.texture(clip, mesh.texture_id, bounds);
    }

    /// The whole of texture `id` (an image, not the font atlas) over `bounds`,
    /// as an embedded PNG.
    fn texture(&mut self, clip: Rect, id: egui::TextureId, bounds: Rect) {
        if id == egui::TextureId::default() {
            return;
        }
        let Some(tex) = self.textures.get(&id) else {
            return;
        };
        let rgb: Vec<u8> = tex
            .pixels
            .iter()
            .flat_map(|c| [c.r(), c.g(), c.b()])
            .collect();
        let png = crate::io::output::png_bytes(tex.size[0], tex.size[1], &rgb);
        let href = format!(
            "data:image/png;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(png)
        );
        let node = Image::new()
            .set("x", bounds.min.x)
            .set("y", bounds.min.y)
            .set("width", bounds.width())
            .set("height", bounds.height())
            .set("preserveAspectRatio", "none")
            .set("href", href);
        self.add(clip, node);
    }
}

/// Lays out `build` as [`super::render_ui_png`] does and writes it as SVG.
#[must_use]
pub fn render_ui_svg(width: u32, height: u32, build: impl FnMut(&mut egui::Ui)) -> Vec<u8> {
    let Laid {
        shapes, textures, ..
    } = lay_out(width, height, build);
    let mut w = Writer {
        textures: &textures,
        defs: Definitions::new(),
        clips: Vec::new(),
        body: Group::new(),
    };
    for ClippedShape {
        clip_rect, shape, ..
    } in &shapes
    {
        w.shape(*clip_rect, shape);
    }
    let doc = Document::new()
        .set("data-producer", crate::io::markers::MARKER)
        .set("viewBox", (0, 0, width, height))
        .set("width", width)
        .set("height", height)
        .add(w.defs)
        .add(
            Rectangle::new()
                .set("width", "100%")
                .set("height", "100%")
                .set("fill", "white"),
        )
        .add(w.body);
    doc.to_string().into_bytes()
}
