// A compute pass that evaluates shaders/ward.wgsl on test cases (appended to it
// by tests/suite/shaders.rs). Keep the Case layout in sync with that test.

struct Case {
    diffuse: vec4<f32>,
    specular: vec4<f32>,
    // f0, sigma_x, sigma_y, unused
    params: vec4<f32>,
    t: vec4<f32>,
    b: vec4<f32>,
    n: vec4<f32>,
    l: vec4<f32>,
    v: vec4<f32>,
}

@group(0) @binding(0) var<storage, read> cases: array<Case>;
// rgb = reflectance factor, w = specular lobe in the local frame
@group(0) @binding(1) var<storage, read_write> results: array<vec4<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= arrayLength(&cases)) {
        return;
    }
    let c = cases[i];
    let p = WardParams(c.diffuse.xyz, c.specular.xyz, c.params.x, c.params.y, c.params.z);
    let f = LocalFrame(c.t.xyz, c.b.xyz, c.n.xyz);
    let m = reflectance_factor(p, f, c.l.xyz, c.v.xyz);
    let lobe = specular_lobe(p.f0, p.sigma_x, p.sigma_y, to_local(f, c.l.xyz), to_local(f, c.v.xyz));
    results[i] = vec4<f32>(m, lobe);
}
