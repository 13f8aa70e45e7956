//! Built-in presets, one per case of the paper (docs/physics.md §8.1), as commented TOML files a user
//! can print (`sanding preset show NAME`) and edit.

/// (name, one-line description, TOML text).
pub const PRESETS: &[(&str, &str, &str)] = &[
    (
        "demo",
        "small block: generate, bond, load, drill, flow, sand (about a minute)",
        include_str!("presets/demo.toml"),
    ),
    (
        "twc-dry",
        "TWC 80 × 15 mm at 60 MPa, no flow: σr, σθ vs Risnes (Fig. 7)",
        include_str!("presets/twc-dry.toml"),
    ),
    (
        "twc-flow",
        "TWC at 60 MPa with P0 = 10 MPa (Fig. 8)",
        include_str!("presets/twc-flow.toml"),
    ),
    (
        "block-iso",
        "120 × 120 × 15 mm block, 60/60 MPa, P0 = 10 MPa (Fig. 14, 16)",
        include_str!("presets/block-iso.toml"),
    ),
    (
        "block-aniso",
        "block, 60/30 MPa, P0 = 10 MPa: V-shaped breakout (Fig. 14, 16)",
        include_str!("presets/block-aniso.toml"),
    ),
    (
        "block-pressure-series",
        "block at 50/50 MPa, P0 = 0.1 … 15 MPa (Fig. 17)",
        include_str!("presets/block-pressure-series.toml"),
    ),
    (
        "step-rate-58",
        "step-rate test ending at 58/20 MPa (Fig. 18, 20)",
        include_str!("presets/step-rate-58.toml"),
    ),
    (
        "step-rate-65",
        "step-rate test ending at 65/1 MPa (Fig. 19, 20)",
        include_str!("presets/step-rate-65.toml"),
    ),
    (
        "sens-dem-steps",
        "DEM steps per flow iteration, 2,500 … 20,000 (Fig. 12)",
        include_str!("presets/sens-dem-steps.toml"),
    ),
    (
        "sens-k-sanded",
        "sanded-zone permeability 1 … 200 D (Fig. 13)",
        include_str!("presets/sens-k-sanded.toml"),
    ),
    (
        "sens-sphere-size",
        "measurement-sphere size (§4.2)",
        include_str!("presets/sens-sphere-size.toml"),
    ),
];

/// The TOML text of a preset.
pub fn preset(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|p| p.0 == name).map(|p| p.2)
}
