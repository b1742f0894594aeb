// One panel of the compare view (appended to shaders/ward.wgsl): the measured
// image, a fit re-rendered under a measured observation with the measurement
// model (docs/model.md#measurement-model) or under a free point light as radiance, or an error heat map
// between two of these; optionally two of them split by a wipe line. The Rust
// side is src/gpu/renderer.rs and src/gpu/panel.rs (bind groups, uniform layout) and its CPU twin
// src/rerender.rs; tests/suite/gpu_render.rs compares the two.

// What a panel shows is fixed per pipeline (override constants), so that the
// shader compiler removes every other path: a CPU rasteriser (lavapipe) would
// otherwise run all branches of a switch it cannot prove uniform. The uniform
// block's `modes` repeat them for the record.
override LEFT_MODE: u32 = 1u;
override RIGHT_MODE: u32 = 1u;
override TONE: u32 = 0u;
override WIPE: bool = false;

// What one side of a panel shows (LEFT_MODE left of the wipe, RIGHT_MODE right).
const SHOW_MEASURED: u32 = 0u;
const SHOW_FIT_A: u32 = 1u;
const SHOW_FIT_B: u32 = 2u;
const SHOW_ERROR_A_MEASURED: u32 = 3u;
const SHOW_ERROR_B_MEASURED: u32 = 4u;
const SHOW_ERROR_A_B: u32 = 5u;

// TONE: how values become colours.
const TONE_SRGB: u32 = 0u;
const TONE_FALSE_COLOUR: u32 = 1u;
// Linear values straight out (tests render into a float target).
const TONE_RAW: u32 = 2u;

// Panel.modes.w: the error measure of the heat maps.
const ERROR_ABS: u32 = 0u;
const ERROR_SQUARED: u32 = 1u;
const ERROR_RELATIVE: u32 = 2u;

struct Panel {
    // uv = view.xy + frag * view.zw, frag in [0, 1] over the panel.
    view: vec4<f32>,
    // Light position in mm; w: 0 = measured observation (LED), 1 = free light,
    // 2 = measured observation under the linear light source (`bar`).
    light: vec4<f32>,
    // Camera position in mm; w: free light's reference distance in mm.
    camera: vec4<f32>,
    // Grey weights of a pan image (rgb); w: colour channel 0..2 of a poly
    // image, -1 for grey, -2 for RGB (a colour image's three channels, or a
    // free light without like for like).
    weights: vec4<f32>,
    // x: exposure factor 2^stops, y: the error that maps to the top of the
    // colour bar, z: wipe position in [0, 1] (> 1: no wipe), w: 1 when the
    // target encodes sRGB itself.
    tone: vec4<f32>,
    // Under a free light, like for like: the LED (mm) of the observation MEAS
    // shows, and in w the free light's reference distance (mm), so that MEAS
    // becomes the radiance its value stands for under that LED; w = 0: MEAS
    // as its reflectance factor.
    meas: vec4<f32>,
    // x: left mode, y: right mode, z: tone mapping, w: error measure.
    modes: vec4<u32>,
    // Image width and height in pixels.
    size: vec4<u32>,
    // The linear light source's corners in mm (long sides 0-1 and 3-2), where
    // light.w = 2.
    bar: array<vec4<f32>, 4>,
}

// Group 0: the material (per-pixel position in mm; the measured image shown).
@group(0) @binding(0) var positions: texture_2d<f32>;
@group(0) @binding(1) var measured: texture_2d<f32>;
// Groups 1 and 2: fits A and B. diffuse.rgb + validity, specular.rgb + F0,
// the local frame's tangent + sigma_x, its normal + sigma_y. The frame (from
// the heightmap, the shading normal and alpha) is computed once on the CPU by
// the Rust model (SvbrdfMaps::frame), so there is no second implementation of
// it here and nothing per frame to recompute.
@group(1) @binding(0) var a_diffuse: texture_2d<f32>;
@group(1) @binding(1) var a_specular: texture_2d<f32>;
@group(1) @binding(2) var a_lobe: texture_2d<f32>;
@group(1) @binding(3) var a_normal: texture_2d<f32>;
@group(2) @binding(0) var b_diffuse: texture_2d<f32>;
@group(2) @binding(1) var b_specular: texture_2d<f32>;
@group(2) @binding(2) var b_lobe: texture_2d<f32>;
@group(2) @binding(3) var b_normal: texture_2d<f32>;
@group(3) @binding(0) var<uniform> panel: Panel;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) frag: vec2<f32>,
}

// A quad over the whole viewport (egui sets it to the panel's rectangle).
@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> VertexOut {
    let x = f32(i & 1u);
    let y = f32((i >> 1u) & 1u);
    var out: VertexOut;
    out.position = vec4<f32>(2.0 * x - 1.0, 1.0 - 2.0 * y, 0.0, 1.0);
    out.frag = vec2<f32>(x, y);
    return out;
}

struct Texel {
    diffuse: vec4<f32>,
    specular: vec4<f32>,
    lobe: vec4<f32>,
    normal: vec4<f32>,
}

// A fit's value at pixel p: the observation value (x) or the free-light
// radiance (xyz); w = 1 where the fit is valid, 0 where it is not.
fn shade(t: Texel, p: vec2<i32>) -> vec4<f32> {
    if (t.diffuse.w < 0.5) {
        return vec4<f32>(0.0);
    }
    let params = WardParams(t.diffuse.xyz, t.specular.xyz, t.specular.w, t.lobe.w, t.normal.w);
    let n = t.normal.xyz;
    let frame = LocalFrame(t.lobe.xyz, cross(n, t.lobe.xyz), n);
    let pos = textureLoad(positions, p, 0).xyz;
    let v = normalize(panel.camera.xyz - pos);
    if (panel.light.w > 1.5) {
        return as_observed(bar_reflectance_factor(params, frame, pos, v));
    }
    if (panel.light.w > 0.5) {
        let rad = point_light_radiance(params, frame, pos, panel.light.xyz, v, panel.camera.w);
        return as_observed(rad);
    }
    let l = normalize(panel.light.xyz - pos);
    return as_observed(reflectance_factor(params, frame, l, v));
}

// Points along the linear light source (BAR_ALONG x BAR_ACROSS = 16 x 1 in
// src/model/bar.rs, whose sum this is; docs/model.md#linear-light-source).
const BAR_ALONG: u32 = 16u;

// The reflectance factor under the whole bar: the sample's radiance over the
// white frame's, both summed over the bar's points. f max(0, n . l) is the
// point-light reflectance factor times max(eps, z . l) / pi.
fn bar_reflectance_factor(p: WardParams, f: LocalFrame, pos: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    var sum = vec3<f32>(0.0);
    var white = 0.0;
    let c0 = panel.bar[0].xyz;
    let c1 = panel.bar[1].xyz;
    let c2 = panel.bar[2].xyz;
    let c3 = panel.bar[3].xyz;
    for (var i = 0u; i < BAR_ALONG; i = i + 1u) {
        let u = (f32(i) + 0.5) / f32(BAR_ALONG);
        let a = c0 + (c1 - c0) * u;
        let b = c3 + (c2 - c3) * u;
        let d = a + (b - a) * 0.5 - pos;
        let d2 = max(dot(d, d), 1e-6);
        let l = d / sqrt(d2);
        let z_dot_l = max(l.z, MIN_Z_DOT_L);
        white = white + z_dot_l / d2;
        sum = sum + reflectance_factor(p, f, l, v) * (z_dot_l / d2);
    }
    return sum / max(white, 1e-30);
}

// RGB values as the observation of panel.weights sees them: its grey weights,
// one colour channel, or (w = -2) RGB as they are.
fn as_observed(m: vec3<f32>) -> vec4<f32> {
    let c = i32(panel.weights.w);
    if (c < -1) {
        return vec4<f32>(m, 1.0);
    }
    var value = dot(panel.weights.xyz, m);
    if (c == 0) {
        value = m.x;
    } else if (c == 1) {
        value = m.y;
    } else if (c == 2) {
        value = m.z;
    }
    return vec4<f32>(value, value, value, 1.0);
}

fn fit_a(p: vec2<i32>) -> vec4<f32> {
    return shade(Texel(
        textureLoad(a_diffuse, p, 0),
        textureLoad(a_specular, p, 0),
        textureLoad(a_lobe, p, 0),
        textureLoad(a_normal, p, 0),
    ), p);
}

fn fit_b(p: vec2<i32>) -> vec4<f32> {
    return shade(Texel(
        textureLoad(b_diffuse, p, 0),
        textureLoad(b_specular, p, 0),
        textureLoad(b_lobe, p, 0),
        textureLoad(b_normal, p, 0),
    ), p);
}

// The measured value (a grey image in all three channels, a colour image's
// three channels as they are); w = 0 where it is masked (-1 in any channel).
fn measured_value(p: vec2<i32>) -> vec4<f32> {
    let m = textureLoad(measured, p, 0).xyz;
    if (min(m.x, min(m.y, m.z)) < 0.0) {
        return vec4<f32>(0.0);
    }
    if (panel.meas.w > 0.0) {
        let pos = textureLoad(positions, p, 0).xyz;
        let r = measured_radiance(m.x, pos, panel.meas.xyz, panel.meas.w);
        return vec4<f32>(r, r, r, 1.0);
    }
    return vec4<f32>(m, 1.0);
}

fn error_of(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    if (a.w < 0.5 || b.w < 0.5) {
        return vec4<f32>(0.0);
    }
    let d = abs(a.xyz - b.xyz);
    var e = d;
    if (panel.modes.w == ERROR_SQUARED) {
        e = d * d;
    } else if (panel.modes.w == ERROR_RELATIVE) {
        e = d / max(abs(b.xyz), vec3<f32>(1e-3));
    }
    return vec4<f32>(e, 2.0);
}

// w: 0 invalid, 1 a value, 2 an error.
fn evaluate(mode: u32, p: vec2<i32>) -> vec4<f32> {
    switch mode {
        case SHOW_MEASURED: {
            return measured_value(p);
        }
        case SHOW_FIT_A: {
            return fit_a(p);
        }
        case SHOW_FIT_B: {
            return fit_b(p);
        }
        case SHOW_ERROR_A_MEASURED: {
            return error_of(fit_a(p), measured_value(p));
        }
        case SHOW_ERROR_B_MEASURED: {
            return error_of(fit_b(p), measured_value(p));
        }
        case SHOW_ERROR_A_B: {
            return error_of(fit_a(p), fit_b(p));
        }
        default: {
            return vec4<f32>(0.0);
        }
    }
}

// A perceptually ordered colour map (a polynomial fit of matplotlib's
// "inferno"), t in [0, 1].
fn inferno(t_in: f32) -> vec3<f32> {
    let t = clamp(t_in, 0.0, 1.0);
    let c0 = vec3<f32>(0.0002189403691192265, 0.001651004631001012, -0.01948089843709184);
    let c1 = vec3<f32>(0.1065134194856116, 0.5639564367884091, 3.932712388889277);
    let c2 = vec3<f32>(11.60249308247187, -3.972853965665698, -15.9423941062914);
    let c3 = vec3<f32>(-41.70399613139459, 17.43639888205313, 44.35414519872813);
    let c4 = vec3<f32>(77.162935699427, -33.40235894210092, -81.80730925738993);
    let c5 = vec3<f32>(-71.31942824499214, 32.62606426397723, 73.20951985803202);
    let c6 = vec3<f32>(25.13112622477341, -12.24266895238567, -23.07032500287172);
    return clamp(c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * (c5 + t * c6))))), vec3<f32>(0.0), vec3<f32>(1.0));
}

fn srgb_encode1(x: f32) -> f32 {
    let c = clamp(x, 0.0, 1.0);
    if (c <= 0.0031308) {
        return 12.92 * c;
    }
    return 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}

fn srgb_encode(x: vec3<f32>) -> vec3<f32> {
    let c = clamp(x, vec3<f32>(0.0), vec3<f32>(1.0));
    let lo = 12.92 * c;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

// sRGB-encoded colour to what the target wants (it may encode itself).
fn to_target(srgb: vec3<f32>) -> vec4<f32> {
    if (panel.tone.w > 0.5) {
        let lo = srgb / 12.92;
        let hi = pow((srgb + 0.055) / 1.055, vec3<f32>(2.4));
        return vec4<f32>(select(hi, lo, srgb <= vec3<f32>(0.04045)), 1.0);
    }
    return vec4<f32>(srgb, 1.0);
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let uv = panel.view.xy + in.frag * panel.view.zw;
    let size = vec2<f32>(panel.size.xy);
    if (uv.x < 0.0 || uv.y < 0.0 || uv.x >= 1.0 || uv.y >= 1.0) {
        // Outside the image.
        return to_target(vec3<f32>(0.09));
    }
    let p = vec2<i32>(floor(uv * size));
    var r: vec4<f32>;
    if (WIPE && in.frag.x >= panel.tone.z) {
        r = evaluate(RIGHT_MODE, p);
    } else {
        r = evaluate(LEFT_MODE, p);
    }
    if (TONE == TONE_RAW) {
        return r;
    }
    // The wipe line.
    if (WIPE && abs(in.frag.x - panel.tone.z) < 0.002) {
        return to_target(vec3<f32>(1.0, 0.85, 0.2));
    }
    if (r.w < 0.5) {
        // Invalid: a dim magenta, never mistaken for black.
        return to_target(vec3<f32>(0.27, 0.0, 0.27));
    }
    if (r.w > 1.5) {
        let e = max(r.x, max(r.y, r.z));
        return to_target(inferno(e / max(panel.tone.y, 1e-12)));
    }
    let v = r.xyz * panel.tone.x;
    if (TONE == TONE_FALSE_COLOUR) {
        let grey = dot(v, vec3<f32>(0.2126, 0.7152, 0.0722));
        return to_target(inferno(srgb_encode1(grey)));
    }
    if (v.x == v.y && v.y == v.z) {
        // Grey (every measured observation): one transfer curve, not three.
        return to_target(vec3<f32>(srgb_encode1(v.x)));
    }
    return to_target(srgb_encode(v));
}
