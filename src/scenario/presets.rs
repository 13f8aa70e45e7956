//! Built-in presets, one per case of the paper (spec §8.1), as commented TOML files a user
//! can print (`sanding preset show NAME`) and edit.

/// (name, one-line description, TOML text).
pub const PRESETS: &[(&str, &str, &str)] = &[(
    "demo",
    "small block: generate, bond, load, drill, flow, sand (about a minute)",
    include_str!("presets/demo.toml"),
)];

/// The TOML text of a preset.
pub fn preset(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|p| p.0 == name).map(|p| p.2)
}
