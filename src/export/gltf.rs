//! The glTF 2.0 writer (docs/export.md#gltf): a quad of the sample's physical
//! size (metres, facing +z, tangent +x) with the material of
//! [`crate::model::pbr`]: metallic-roughness with metallic 0, plus
//! `KHR_materials_specular` and `KHR_materials_anisotropy`. The document is
//! built as `gltf-json`'s typed model (deserialised, validated against its
//! indices and enums, then serialised by it).

use super::convert::PbrMaps;
use super::textures::Slot;
use gltf_json as json;

/// The textures the glTF material uses, in its texture order.
pub const SLOTS: [Slot; 6] = [
    Slot::BaseColour,
    Slot::MetallicRoughness,
    Slot::Normal,
    Slot::Specular,
    Slot::SpecularColour,
    Slot::Anisotropy,
];

/// The binary buffer of the quad: positions, normals, tangents, texture
/// coordinates (4 vertices each) and 6 `u16` indices.
#[must_use]
pub fn quad_buffer(width_m: f32, height_m: f32) -> Vec<u8> {
    let positions = [
        [0.0, 0.0, 0.0],
        [width_m, 0.0, 0.0],
        [width_m, height_m, 0.0],
        [0.0, height_m, 0.0],
    ];
    // Image row 0 is the top of the sample: v = 0 there (glTF's UV origin is
    // the image's top left).
    let uv = [[0.0f32, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
    let mut out = Vec::with_capacity(4 * (12 + 12 + 16 + 8) + 12);
    for p in positions {
        out.extend(p.iter().flat_map(|x: &f32| x.to_le_bytes()));
    }
    for _ in 0..4 {
        out.extend([0.0f32, 0.0, 1.0].iter().flat_map(|x| x.to_le_bytes()));
    }
    for _ in 0..4 {
        out.extend([1.0f32, 0.0, 0.0, 1.0].iter().flat_map(|x| x.to_le_bytes()));
    }
    for t in uv {
        out.extend(t.iter().flat_map(|x| x.to_le_bytes()));
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        out.extend(i.to_le_bytes());
    }
    out
}

/// The `.gltf` document for `maps` (buffer `material.bin`, textures by
/// [`SLOTS`]' file names), with `provenance` as `asset.extras`.
pub fn document(maps: &PbrMaps, provenance: &serde_json::Value) -> Result<String, String> {
    let (w, h) = (maps.width_mm / 1000.0, maps.height_mm / 1000.0);
    let bin = quad_buffer(w, h);
    let k = maps.specular_colour_scale();
    let tex = |slot: Slot| SLOTS.iter().position(|s| *s == slot).unwrap_or(0);
    let v = serde_json::json!({
        "asset": {
            "version": "2.0",
            "generator": format!("svbrdf-inspector {}", env!("CARGO_PKG_VERSION")),
            "extras": provenance,
        },
        "extensionsUsed": ["KHR_materials_specular", "KHR_materials_anisotropy"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "sample"}],
        "meshes": [{"name": "sample", "primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TANGENT": 2, "TEXCOORD_0": 3},
            "indices": 4, "material": 0, "mode": 4
        }]}],
        "buffers": [{"uri": "material.bin", "byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48, "target": 34962},
            {"buffer": 0, "byteOffset": 48, "byteLength": 48, "target": 34962},
            {"buffer": 0, "byteOffset": 96, "byteLength": 64, "target": 34962},
            {"buffer": 0, "byteOffset": 160, "byteLength": 32, "target": 34962},
            {"buffer": 0, "byteOffset": 192, "byteLength": 12, "target": 34963}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0.0, 0.0, 0.0], "max": [w, h, 0.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC4"},
            {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 4, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071}],
        "images": SLOTS.iter().map(|s| serde_json::json!({"uri": s.file(), "mimeType": "image/png"})).collect::<Vec<_>>(),
        "textures": (0..SLOTS.len()).map(|i| serde_json::json!({"sampler": 0, "source": i})).collect::<Vec<_>>(),
        "materials": [{
            "name": "svbrdf-inspector export",
            "pbrMetallicRoughness": {
                "baseColorTexture": {"index": tex(Slot::BaseColour)},
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
                "metallicRoughnessTexture": {"index": tex(Slot::MetallicRoughness)}
            },
            "normalTexture": {"index": tex(Slot::Normal)},
            "extensions": {
                "KHR_materials_specular": {
                    "specularFactor": 1.0,
                    "specularTexture": {"index": tex(Slot::Specular)},
                    "specularColorFactor": [k, k, k],
                    "specularColorTexture": {"index": tex(Slot::SpecularColour)}
                },
                "KHR_materials_anisotropy": {
                    "anisotropyStrength": 1.0,
                    "anisotropyRotation": 0.0,
                    "anisotropyTexture": {"index": tex(Slot::Anisotropy)}
                }
            }
        }]
    });
    let root: json::Root = serde_json::from_value(v)
        .map_err(|e| format!("the glTF model refused the document: {e}"))?;
    let mut problems = Vec::new();
    json::validation::Validate::validate(&root, &root, json::Path::new, &mut |path, err| {
        problems.push(format!("{}: {err}", path()));
    });
    if !problems.is_empty() {
        return Err(format!(
            "the glTF document is invalid: {}",
            problems.join("; ")
        ));
    }
    json::serialize::to_string_pretty(&root).map_err(|e| e.to_string())
}
