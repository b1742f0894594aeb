// The learned fit's CNN on the GPU, one convolution per dispatch: the twin
// of burn's Conv2d as src/learned/net.rs configures it (host:
// src/learned/infer/gpu.rs, checked against burn on lavapipe).

// One convolution of a [cin, h, w] tile, zero-padded by `pad` (same size
// out): weights [cout, cin, k, k], then a bias per output channel; the
// residual (same shape as the output) added when `residual` is 1, then ReLU
// when `relu` is 1.
struct ConvParams {
    cin: u32,
    cout: u32,
    k: u32,
    dilation: u32,
    w: u32,
    h: u32,
    pad: u32,
    relu: u32,
    residual: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> cp: ConvParams;
@group(0) @binding(1) var<storage, read> conv_in: array<f32>;
@group(0) @binding(2) var<storage, read> conv_w: array<f32>;
@group(0) @binding(3) var<storage, read> conv_res: array<f32>;
@group(0) @binding(4) var<storage, read_write> conv_out: array<f32>;

@compute @workgroup_size(64)
fn conv(@builtin(global_invocation_id) id: vec3<u32>) {
    let plane = cp.w * cp.h;
    let i = id.x;
    if (i >= plane * cp.cout) {
        return;
    }
    let o = i / plane;
    let x = i32(i % cp.w);
    let y = i32((i % plane) / cp.w);
    var acc = conv_w[cp.cout * cp.cin * cp.k * cp.k + o];
    for (var c = 0u; c < cp.cin; c++) {
        for (var ky = 0u; ky < cp.k; ky++) {
            let yy = y + i32(ky * cp.dilation) - i32(cp.pad);
            if (yy < 0 || yy >= i32(cp.h)) {
                continue;
            }
            for (var kx = 0u; kx < cp.k; kx++) {
                let xx = x + i32(kx * cp.dilation) - i32(cp.pad);
                if (xx < 0 || xx >= i32(cp.w)) {
                    continue;
                }
                let wv = conv_w[((o * cp.cin + c) * cp.k + ky) * cp.k + kx];
                acc = fma(wv, conv_in[c * plane + u32(yy) * cp.w + u32(xx)], acc);
            }
        }
    }
    if (cp.residual == 1u) {
        acc += conv_res[i];
    }
    if (cp.relu == 1u) {
        acc = max(acc, 0.0);
    }
    conv_out[i] = acc;
}
