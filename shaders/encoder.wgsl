// The learned fit's set encoder on the GPU (appended to shaders/ward.wgsl):
// every observation of a pixel becomes a token, through the shared layer, then
// mean and max pooling. The twin of `token_features` and `EncoderWeights::pool`
// in src/learned; the host is src/learned/infer/gpu.rs, whose test on lavapipe
// checks it against the CPU. The CNN is shaders/cnn.wgsl.

// Values per token and the encoder's width (TOKEN_FEATURES, ENCODER_WIDTH).
const FEATURES: u32 = 15u;
const WIDTH: u32 = 32u;
// Pixels per tile of an observation stack (8 x 8, io::observations::TILE).
const TILE: u32 = 8u;
const TILE_PIXELS: u32 = 64u;
const LUMINANCE: vec3<f32> = vec3<f32>(0.2126, 0.7152, 0.0722);

struct EncodeParams {
    // Image width, the band's first pixel row, rows in the band, tiles along x.
    width: u32,
    row0: u32,
    rows: u32,
    tiles_x: u32,
    // Images in the first and second stack, point-lit images, all observations.
    first_images: u32,
    second_images: u32,
    images: u32,
    total: u32,
}

// One image: where its light and camera are (w = 1 a point in mm, w = 0 a
// unit direction) and what it reads: kind 0 a pan image (one value of the
// first stack), 1 a colour image (three of the second), 2 a directional image
// (three of the first, white-frame scaled); index the image's (first) slot.
struct Image {
    light: vec4<f32>,
    camera: vec4<f32>,
    kind: u32,
    index: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> ep: EncodeParams;
@group(0) @binding(1) var<storage, read> first: array<u32>;
@group(0) @binding(2) var<storage, read> second: array<u32>;
@group(0) @binding(3) var<storage, read> images: array<Image>;
@group(0) @binding(4) var<storage, read> positions: array<vec4<f32>>;
// FEATURES x WIDTH weights (feature-major), then WIDTH biases.
@group(0) @binding(5) var<storage, read> enc_w: array<f32>;
// Per pixel of the band: 2 WIDTH + 1 pooled values, then the valid count.
@group(0) @binding(6) var<storage, read_write> pooled: array<f32>;
@group(0) @binding(7) var<storage, read_write> counts: array<u32>;

// The f16 bits of value `image` of a band pixel in a stack of `n` images,
// stored as the raw tile blocks of the band's tile rows, two values per u32.
fn stack_bits(second_stack: bool, n: u32, image: u32, col: u32, row: u32) -> u32 {
    let tile = (row / TILE) * ep.tiles_x + col / TILE;
    let at = (tile * n + image) * TILE_PIXELS + (row % TILE) * TILE + col % TILE;
    var word: u32;
    if (second_stack) {
        word = second[at / 2u];
    } else {
        word = first[at / 2u];
    }
    return (word >> (16u * (at % 2u))) & 0xffffu;
}

// io::observations::is_valid: not negative (but -0), finite.
fn bits_valid(b: u32) -> bool {
    let non_negative = (b & 0x8000u) == 0u || b == 0x8000u;
    let finite = (b & 0x7c00u) != 0x7c00u;
    return non_negative && finite;
}

fn bits_value(b: u32) -> f32 {
    return unpack2x16float(b).x;
}

fn towards(place: vec4<f32>, p: vec3<f32>) -> vec3<f32> {
    if (place.w > 0.5) {
        return normalize(place.xyz - p);
    }
    return place.xyz;
}

// tokens::token_features.
fn token_features(grey: f32, rgb: vec3<f32>, colour: bool, l: vec3<f32>, v: vec3<f32>) -> array<f32, 15> {
    let y = max(grey, 0.0);
    let inv = 1.0 / (1.0 + y);
    var c = vec3<f32>(0.0);
    var flag = 0.0;
    if (colour) {
        c = max(rgb, vec3<f32>(0.0)) * inv;
        flag = 1.0;
    }
    let h = normalize(l + v);
    return array<f32, 15>(
        log(0.01 + y), y * inv, c.x, c.y, c.z, flag,
        l.x, l.y, l.z, v.x, v.y, v.z, h.x, h.y, h.z
    );
}

@compute @workgroup_size(64)
fn encode(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= ep.width * ep.rows) {
        return;
    }
    let col = i % ep.width;
    let row = i / ep.width;
    let p = positions[i].xyz;
    var sum: array<f32, 32>;
    var mx: array<f32, 32>;
    for (var e = 0u; e < WIDTH; e++) {
        sum[e] = 0.0;
        mx[e] = 0.0;
    }
    var n = 0u;
    for (var k = 0u; k < ep.images; k++) {
        let g = images[k];
        let l = towards(g.light, p);
        let v = towards(g.camera, p);
        var grey: f32;
        var rgb = vec3<f32>(0.0);
        var colour = false;
        if (g.kind == 0u) {
            let b = stack_bits(false, ep.first_images, g.index, col, row);
            if (!bits_valid(b)) {
                continue;
            }
            grey = bits_value(b);
        } else {
            let second_stack = g.kind == 1u;
            let count = select(ep.first_images, ep.second_images, second_stack);
            let b0 = stack_bits(second_stack, count, g.index, col, row);
            let b1 = stack_bits(second_stack, count, g.index + 1u, col, row);
            let b2 = stack_bits(second_stack, count, g.index + 2u, col, row);
            if (!(bits_valid(b0) && bits_valid(b1) && bits_valid(b2))) {
                continue;
            }
            var scale = 1.0;
            if (g.kind == 2u) {
                // measurement::white_frame_scale
                scale = 1.0 / max(l.z, MIN_Z_DOT_L);
            }
            rgb = vec3<f32>(bits_value(b0), bits_value(b1), bits_value(b2)) * scale;
            grey = dot(LUMINANCE, rgb);
            colour = true;
        }
        let t = token_features(grey, rgb, colour, l, v);
        n += 1u;
        var a: array<f32, 32>;
        for (var e = 0u; e < WIDTH; e++) {
            a[e] = enc_w[FEATURES * WIDTH + e];
        }
        for (var f = 0u; f < FEATURES; f++) {
            let tf = t[f];
            for (var e = 0u; e < WIDTH; e++) {
                a[e] = fma(enc_w[f * WIDTH + e], tf, a[e]);
            }
        }
        for (var e = 0u; e < WIDTH; e++) {
            let x = max(a[e], 0.0);
            sum[e] += x;
            mx[e] = max(mx[e], x);
        }
    }
    let inv = 1.0 / f32(max(n, 1u));
    let base = i * (2u * WIDTH + 1u);
    for (var e = 0u; e < WIDTH; e++) {
        pooled[base + e] = sum[e] * inv;
        pooled[base + WIDTH + e] = mx[e];
    }
    pooled[base + 2u * WIDTH] = f32(n) / f32(max(ep.total, 1u));
    counts[i] = n;
}
