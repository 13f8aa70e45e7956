//! Named materials: `[material]` tables shipped with the program, chosen by
//! `[material] preset = "NAME"` in a scenario, `--material NAME` on the command line, or
//! `sanding.material(NAME)` in Python. `sanding material list|show NAME` prints them. A
//! scenario's own `[material]` keys override the named material's, key by key.

use super::{MaterialSection, ScenarioError};

/// (name, one-line description, the TOML file: its `[material]` table and, for a
/// calibrated material, the record of its calibration).
pub const MATERIALS: &[(&str, &str, &str)] = &[
    (
        "table2",
        "Table 2 of the paper as read (30 % of contacts bonded, λ̄ ~ U(0, 1)); the default",
        include_str!("materials/table2.toml"),
    ),
    (
        "castlegate",
        "Castlegate sandstone calibrated toward Table 1 on full-size plugs, 3 seeds (docs/lab.md)",
        include_str!("materials/castlegate.toml"),
    ),
];

/// The TOML file of the named material.
pub fn material_text(name: &str) -> Option<&'static str> {
    MATERIALS.iter().find(|m| m.0 == name).map(|m| m.2)
}

fn unknown(name: &str) -> ScenarioError {
    ScenarioError::Invalid {
        key: "material.preset".into(),
        message: format!(
            "no material {name:?}; materials: {}",
            MATERIALS.iter().map(|m| m.0).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// The `[material]` table of a named material's file.
fn table_of(name: &str) -> Result<toml::Table, ScenarioError> {
    let text = material_text(name).ok_or_else(|| unknown(name))?;
    let mut file: toml::Table = toml::from_str(text).expect("a built-in material parses");
    match file.remove("material") {
        Some(toml::Value::Table(t)) => Ok(t),
        _ => unreachable!("a built-in material has a [material] table"),
    }
}

/// A `[material]` table with its `preset` resolved: the named material's keys, then the
/// table's own (which win). A table without `preset` is returned as it is.
pub fn resolve(table: &toml::Table) -> Result<toml::Table, ScenarioError> {
    let name = match table.get("preset") {
        None => return Ok(table.clone()),
        Some(toml::Value::String(s)) => s.as_str(),
        Some(v) => {
            return Err(ScenarioError::Invalid {
                key: "material.preset".into(),
                message: format!("must be a material's name in quotes, got {v}"),
            })
        }
    };
    let mut t = table_of(name)?;
    t.extend(table.iter().map(|(k, v)| (k.clone(), v.clone())));
    Ok(t)
}

/// The named material as a scenario's `[material]` section (with `preset` set to it).
pub fn named(name: &str) -> Result<MaterialSection, ScenarioError> {
    let mut t = table_of(name)?;
    t.insert("preset".into(), toml::Value::String(name.into()));
    let m: MaterialSection = toml::Value::Table(t)
        .try_into()
        .expect("a built-in material is a valid [material] table");
    Ok(m)
}

/// The material `--material ARG` names: a named material, else the `[material]` table of
/// the file at path `arg` (a scenario, or a file holding only that table; its other tables
/// are ignored), checked by the scenario's own rules.
pub fn load(arg: &str) -> Result<MaterialSection, ScenarioError> {
    if material_text(arg).is_some() {
        return named(arg);
    }
    let text = std::fs::read_to_string(arg).map_err(|e| {
        ScenarioError::Parse(format!(
            "--material {arg}: neither a named material ({}) nor a readable file: {e}",
            MATERIALS.iter().map(|m| m.0).collect::<Vec<_>>().join(", ")
        ))
    })?;
    of_text(&text).map_err(|e| ScenarioError::Parse(format!("{arg}: {e}")))
}

/// The `[material]` table of TOML `text` (Table 2 for the keys it does not set), its preset
/// resolved, checked as a scenario's would be; a text without one is refused.
pub fn of_text(text: &str) -> Result<MaterialSection, ScenarioError> {
    let raw: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
    let own = match raw.get("material") {
        // A file without one (a misspelt header) would silently be Table 2.
        None => {
            return Err(ScenarioError::Parse(
                "no [material] table (a material file holds one, as `sanding lab calibrate` \
                 writes it, or is a scenario file)"
                    .into(),
            ))
        }
        Some(toml::Value::Table(t)) => t.clone(),
        Some(_) => return Err(ScenarioError::Parse("material: must be a table".into())),
    };
    let m: MaterialSection =
        toml::Value::Table(resolve(&own)?)
            .try_into()
            .map_err(|e: toml::de::Error| {
                ScenarioError::Parse(format!("[material]: {}", e.message()))
            })?;
    // The scenario's rules for these keys, on the demo preset as a carrier.
    let mut s = super::Scenario::from_toml(super::presets::preset("demo").expect("demo exists"))?;
    s.material = m.clone();
    s.validate()?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table2_is_the_default_material() {
        let m = named("table2").unwrap();
        assert_eq!(m.preset.as_deref(), Some("table2"));
        assert_eq!(
            MaterialSection { preset: None, ..m },
            MaterialSection::default()
        );
    }

    #[test]
    fn every_material_is_valid_and_listed_once() {
        let mut seen = std::collections::BTreeSet::new();
        for (name, about, _) in MATERIALS {
            assert!(seen.insert(*name) && !about.is_empty());
            let demo = super::super::presets::preset("demo").unwrap();
            let mut s = super::super::Scenario::from_toml(demo).unwrap();
            s.material = named(name).unwrap();
            s.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }

    #[test]
    fn own_keys_override_the_named_material() {
        let t: toml::Table = toml::from_str("preset = \"table2\"\nfriction = 0.5").unwrap();
        let r = resolve(&t).unwrap();
        assert_eq!(r["friction"].as_float(), Some(0.5));
        assert_eq!(r["bond_fraction"].as_float(), Some(0.3));
        let t: toml::Table = toml::from_str("preset = \"granite\"").unwrap();
        let e = resolve(&t).unwrap_err().to_string();
        assert!(e.contains("material.preset") && e.contains("table2"), "{e}");
        let t: toml::Table = toml::from_str("preset = 3").unwrap();
        assert!(resolve(&t).unwrap_err().to_string().contains("in quotes"));
    }

    #[test]
    fn a_material_only_file_is_read_and_checked() {
        let m = of_text("[material]\nfriction = 0.5\n").unwrap();
        assert_eq!(
            m,
            MaterialSection {
                friction: 0.5,
                ..MaterialSection::default()
            }
        );
        let e = of_text("[material]\nbond_fraction = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("material.bond_fraction"), "{e}");
        let e = of_text("[material]\nfrction = 0.5\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("frction"), "{e}");
        let e = of_text("[materail]\nfriction = 0.5\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no [material] table"), "{e}");
    }
}
