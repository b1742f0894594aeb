//! The USD writer (docs/export.md#usd): a text layer (`.usda`) with the
//! sample as a quad in millimetres (`metersPerUnit` 0.001, z up) bound to a
//! `UsdPreviewSurface` in its specular workflow; our provenance in the
//! layer's `customLayerData`.

use super::convert::PbrMaps;
use super::textures::Slot;
use std::fmt::Write as _;

/// The textures the USD layer reads.
pub const SLOTS: [Slot; 4] = [
    Slot::BaseColour,
    Slot::SpecularF0,
    Slot::RoughnessIsotropic,
    Slot::Normal,
];

/// Quotes a string for USD.
#[must_use]
pub fn usd_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn texture(name: &str, slot: Slot, space: &str, output: &str, normal: bool) -> String {
    let remap = if normal {
        "                float4 inputs:scale = (2, 2, 2, 1)\n                float4 inputs:bias = (-1, -1, -1, 0)\n"
    } else {
        ""
    };
    format!(
        "            def Shader \"{name}\"\n            {{\n                uniform token info:id = \"UsdUVTexture\"\n                asset inputs:file = @./{file}@\n                token inputs:sourceColorSpace = \"{space}\"\n                float2 inputs:st.connect = </Sample/Materials/Material/PrimvarST.outputs:result>\n                token inputs:wrapS = \"clamp\"\n                token inputs:wrapT = \"clamp\"\n{remap}                {output}\n            }}\n",
        file = slot.file()
    )
}

/// The `.usda` layer for `maps`; `summary` go into `customLayerData` as
/// strings, `provenance` (JSON) as one string.
#[must_use]
pub fn document(
    maps: &PbrMaps,
    summary: &[(&str, String)],
    provenance: &serde_json::Value,
) -> String {
    let (w, h) = (maps.width_mm, maps.height_mm);
    let mut data = format!(
        "        string generator = {}\n",
        usd_string(&format!("svbrdf-inspector {}", env!("CARGO_PKG_VERSION")))
    );
    for (k, v) in summary {
        let _ = writeln!(data, "        string {k} = {}", usd_string(v));
    }
    let _ = writeln!(
        data,
        "        string provenance = {}",
        usd_string(&provenance.to_string())
    );
    let mut s = format!(
        "#usda 1.0\n(\n    customLayerData = {{\n{data}    }}\n    defaultPrim = \"Sample\"\n    metersPerUnit = 0.001\n    upAxis = \"Z\"\n)\n\n"
    );
    s += "def Xform \"Sample\" (\n    kind = \"component\"\n)\n{\n";
    let _ = write!(
        s,
        "    def Mesh \"Quad\" (\n        prepend apiSchemas = [\"MaterialBindingAPI\"]\n    )\n    {{\n        float3[] extent = [(0, 0, 0), ({w}, {h}, 0)]\n        int[] faceVertexCounts = [4]\n        int[] faceVertexIndices = [0, 1, 2, 3]\n        rel material:binding = </Sample/Materials/Material>\n        normal3f[] normals = [(0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1)] (\n            interpolation = \"vertex\"\n        )\n        point3f[] points = [(0, 0, 0), ({w}, 0, 0), ({w}, {h}, 0), (0, {h}, 0)]\n        texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (\n            interpolation = \"vertex\"\n        )\n        uniform token subdivisionScheme = \"none\"\n    }}\n\n"
    );
    s += "    def Scope \"Materials\"\n    {\n        def Material \"Material\"\n        {\n            token outputs:surface.connect = </Sample/Materials/Material/Surface.outputs:surface>\n\n";
    s += "            def Shader \"Surface\"\n            {\n                uniform token info:id = \"UsdPreviewSurface\"\n                color3f inputs:diffuseColor.connect = </Sample/Materials/Material/BaseColor.outputs:rgb>\n                float inputs:metallic = 0\n                normal3f inputs:normal.connect = </Sample/Materials/Material/Normal.outputs:rgb>\n                float inputs:roughness.connect = </Sample/Materials/Material/Roughness.outputs:r>\n                color3f inputs:specularColor.connect = </Sample/Materials/Material/SpecularF0.outputs:rgb>\n                int inputs:useSpecularWorkflow = 1\n                token outputs:surface\n            }\n\n";
    s += "            def Shader \"PrimvarST\"\n            {\n                uniform token info:id = \"UsdPrimvarReader_float2\"\n                string inputs:varname = \"st\"\n                float2 outputs:result\n            }\n\n";
    s += &texture(
        "BaseColor",
        Slot::BaseColour,
        "sRGB",
        "float3 outputs:rgb",
        false,
    );
    s += &texture(
        "SpecularF0",
        Slot::SpecularF0,
        "sRGB",
        "float3 outputs:rgb",
        false,
    );
    s += &texture(
        "Roughness",
        Slot::RoughnessIsotropic,
        "raw",
        "float outputs:r",
        false,
    );
    s += &texture("Normal", Slot::Normal, "raw", "float3 outputs:rgb", true);
    s += "        }\n    }\n}\n";
    s
}
