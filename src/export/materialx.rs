//! The MaterialX writer (docs/export.md#materialx): a `standard_surface` fed
//! by image nodes, in a `surfacematerial`. MaterialX documents hold no
//! geometry; the sample's size and our provenance are attributes of the
//! document.

use super::convert::PbrMaps;
use super::textures::Slot;
use crate::model::pbr::DIELECTRIC_F0;
use std::fmt::Write as _;

/// The textures the MaterialX document reads.
pub const SLOTS: [Slot; 7] = [
    Slot::BaseColour,
    Slot::Specular,
    Slot::SpecularColour,
    Slot::RoughnessIsotropic,
    Slot::AnisotropyStrength,
    Slot::AnisotropyRotation,
    Slot::Normal,
];

/// Escapes text for an XML attribute.
#[must_use]
pub fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\n', "&#10;")
}

fn image(name: &str, kind: &str, slot: Slot, colour: bool) -> String {
    let space = if colour { "srgb_texture" } else { "lin_rec709" };
    format!(
        "  <image name=\"{name}\" type=\"{kind}\">\n    <input name=\"file\" type=\"filename\" value=\"{}\" colorspace=\"{space}\" />\n  </image>\n",
        slot.file()
    )
}

/// The `.mtlx` document for `maps`, `provenance` (JSON) as an attribute.
#[must_use]
pub fn document(maps: &PbrMaps, provenance: &serde_json::Value) -> String {
    let k = maps.specular_colour_scale();
    let mut s = String::from("<?xml version=\"1.0\"?>\n");
    let _ = writeln!(
        s,
        "<materialx version=\"1.39\" colorspace=\"lin_rec709\" svbrdf_generator=\"svbrdf-inspector {}\" svbrdf_size_mm=\"{} {}\" svbrdf_provenance=\"{}\">",
        env!("CARGO_PKG_VERSION"),
        maps.width_mm,
        maps.height_mm,
        xml_escape(&provenance.to_string())
    );
    s += &image("base_color_image", "color3", Slot::BaseColour, true);
    s += &image("specular_image", "float", Slot::Specular, false);
    s += &image("specular_color_image", "color3", Slot::SpecularColour, true);
    s += &image("roughness_image", "float", Slot::RoughnessIsotropic, false);
    s += &image("anisotropy_image", "float", Slot::AnisotropyStrength, false);
    s += &image("rotation_image", "float", Slot::AnisotropyRotation, false);
    s += &image("normal_image", "vector3", Slot::Normal, false);
    // The texture holds k / K; standard_surface's specular colour is k
    // (its specular IOR 1.5 gives glTF's F0 of 0.04).
    let _ = write!(
        s,
        "  <multiply name=\"specular_color\" type=\"color3\">\n    <input name=\"in1\" type=\"color3\" nodename=\"specular_color_image\" />\n    <input name=\"in2\" type=\"color3\" value=\"{k}, {k}, {k}\" />\n  </multiply>\n"
    );
    s += "  <normalmap name=\"normal_map\" type=\"vector3\">\n    <input name=\"in\" type=\"vector3\" nodename=\"normal_image\" />\n  </normalmap>\n";
    let _ = write!(
        s,
        "  <standard_surface name=\"surface\" type=\"surfaceshader\">\n    <input name=\"base\" type=\"float\" value=\"1.0\" />\n    <input name=\"base_color\" type=\"color3\" nodename=\"base_color_image\" />\n    <input name=\"metalness\" type=\"float\" value=\"0.0\" />\n    <input name=\"specular\" type=\"float\" nodename=\"specular_image\" />\n    <input name=\"specular_color\" type=\"color3\" nodename=\"specular_color\" />\n    <input name=\"specular_IOR\" type=\"float\" value=\"{ior}\" />\n    <input name=\"specular_roughness\" type=\"float\" nodename=\"roughness_image\" />\n    <input name=\"specular_anisotropy\" type=\"float\" nodename=\"anisotropy_image\" />\n    <input name=\"specular_rotation\" type=\"float\" nodename=\"rotation_image\" />\n    <input name=\"normal\" type=\"vector3\" nodename=\"normal_map\" />\n  </standard_surface>\n",
        ior = ior_of_f0(DIELECTRIC_F0)
    );
    s += "  <surfacematerial name=\"material\" type=\"material\">\n    <input name=\"surfaceshader\" type=\"surfaceshader\" nodename=\"surface\" />\n  </surfacematerial>\n";
    s += "</materialx>\n";
    s
}

/// The index of refraction whose normal-incidence Fresnel reflectance is `f0`.
#[must_use]
pub fn ior_of_f0(f0: f32) -> f32 {
    let r = f0.sqrt();
    (1.0 + r) / (1.0 - r)
}
