//! The options every lab test takes, in the units a user types them (mm, MPa, GPa, %),
//! and their one reading into [`TestParams`]. `sanding lab` and the Python `sanding.lab`
//! both go through [`LabOptions::test_params`], so they build the same test from the same
//! options and refuse the same bad ones.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{LabError, Material, SpecimenParams, TestParams};

/// A lab test's specimen and material as the user sets them. `None` keeps the default:
/// the 1-inch plug and Table 2 (or the `material` file's values).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabOptions {
    /// The small specimen (R = 6 mm, h = 12 mm) instead of the plug Ø 25 × 50 mm.
    pub small: bool,
    /// Specimen radius (mm); the height becomes twice it unless `height_mm` is given.
    pub radius_mm: Option<f64>,
    pub height_mm: Option<f64>,
    /// Seed of the packing and of the bonded-contact choice.
    pub seed: u64,
    /// Axial strain rate (1/s) in density-scaled time.
    pub strain_rate: f64,
    /// Axial strain (%) at which a test stops if the post-peak drop has not come.
    pub strain_cap_pct: f64,
    /// The starting material: a named material (`sanding material list`), else a scenario
    /// file whose `[material]` table it is.
    pub material: Option<PathBuf>,
    pub contact_modulus_gpa: Option<f64>,
    pub stiffness_ratio: Option<f64>,
    pub friction: Option<f64>,
    pub bond_modulus_gpa: Option<f64>,
    pub bond_stiffness_ratio: Option<f64>,
    pub bond_tensile_mpa: Option<f64>,
    pub bond_shear_mpa: Option<f64>,
    /// Multiplies both bond strengths, after the explicit values.
    pub bond_strength_scale: f64,
    pub bond_fraction: Option<f64>,
    /// λ̄ drawn from U(min, max); min = max for a fixed λ̄.
    pub bond_radius_multiplier: Option<(f64, f64)>,
    /// Target porosity of the packing's generation.
    pub porosity: Option<f64>,
    /// Isotropic stress (MPa) at which the packing is seated and bonded.
    pub seat_stress_mpa: Option<f64>,
    /// Floater elimination before bonding ([`SpecimenParams::eliminate_floaters`]).
    pub eliminate_floaters: bool,
}

impl Default for LabOptions {
    fn default() -> Self {
        let t = TestParams::default();
        Self {
            small: false,
            radius_mm: None,
            height_mm: None,
            seed: 1,
            strain_rate: t.strain_rate,
            strain_cap_pct: t.strain_cap * 100.0,
            material: None,
            contact_modulus_gpa: None,
            stiffness_ratio: None,
            friction: None,
            bond_modulus_gpa: None,
            bond_stiffness_ratio: None,
            bond_tensile_mpa: None,
            bond_shear_mpa: None,
            bond_strength_scale: 1.0,
            bond_fraction: None,
            bond_radius_multiplier: None,
            porosity: None,
            seat_stress_mpa: None,
            eliminate_floaters: false,
        }
    }
}

impl LabOptions {
    /// The test these options describe (unconfined; set `confining` for a triaxial test).
    /// `spell` gives an option's name as the user wrote it (`--seat-stress-mpa` on the
    /// command line, `seat_stress_mpa` in Python) for the error messages.
    pub fn test_params(&self, spell: impl Fn(&str) -> String) -> Result<TestParams, LabError> {
        let bad = |field: &str, msg: String| LabError::Invalid(format!("{} {msg}", spell(field)));
        let mut sp = if self.small {
            SpecimenParams::small()
        } else {
            SpecimenParams::standard()
        };
        if let Some(r) = self.radius_mm {
            sp.radius = r * 1e-3;
            sp.height = 2.0 * sp.radius;
        }
        if let Some(h) = self.height_mm {
            sp.height = h * 1e-3;
        }
        sp.seed = self.seed;
        if let Some(n) = self.porosity {
            sp.porosity = n;
        }
        if let Some(s) = self.seat_stress_mpa {
            if !(s > 0.0 && s <= 100.0) {
                return Err(bad(
                    "seat_stress_mpa",
                    format!("must be in (0, 100] MPa, got {s}"),
                ));
            }
            sp.seat_stress = s * 1e6;
        }
        sp.eliminate_floaters = self.eliminate_floaters;
        let mut m = Material::default();
        if let Some(f) = &self.material {
            let sec = crate::scenario::materials::load(&f.to_string_lossy())
                .map_err(|e| LabError::Invalid(e.to_string()))?;
            m = Material::from_section(&sec);
        }
        let set = |dst: &mut f64, v: Option<f64>, unit: f64| {
            if let Some(v) = v {
                *dst = v * unit;
            }
        };
        set(&mut m.contact_modulus, self.contact_modulus_gpa, 1e9);
        set(&mut m.stiffness_ratio, self.stiffness_ratio, 1.0);
        set(&mut m.friction, self.friction, 1.0);
        set(&mut m.bond_modulus, self.bond_modulus_gpa, 1e9);
        set(&mut m.bond_stiffness_ratio, self.bond_stiffness_ratio, 1.0);
        set(&mut m.bond_tensile_strength, self.bond_tensile_mpa, 1e6);
        set(&mut m.bond_shear_strength, self.bond_shear_mpa, 1e6);
        set(&mut m.bond_fraction, self.bond_fraction, 1.0);
        if !(0.0..=1.0).contains(&m.bond_fraction) {
            return Err(bad(
                "bond_fraction",
                format!("must be in [0, 1], got {}", m.bond_fraction),
            ));
        }
        if let Some((lo, hi)) = self.bond_radius_multiplier {
            if !((1e-6..=1.0).contains(&lo) && (lo..=1.0).contains(&hi)) {
                return Err(bad(
                    "bond_radius_multiplier",
                    format!("must be LO,HI with 1e-6 <= LO <= HI <= 1, got {lo},{hi}"),
                ));
            }
            m.radius_multiplier_min = lo;
            m.radius_multiplier_max = hi;
        }
        for (field, v, lo, hi) in [
            ("strain_rate", self.strain_rate, 0.0, 1000.0),
            ("strain_cap_pct", self.strain_cap_pct, 0.0, 100.0),
        ] {
            if !(v > lo && v <= hi) {
                return Err(bad(field, format!("must be in ({lo}, {hi}], got {v}")));
            }
        }
        for (field, v) in [("radius_mm", self.radius_mm), ("height_mm", self.height_mm)] {
            if let Some(v) = v.filter(|v| !(*v > 0.0 && *v <= 1000.0)) {
                return Err(bad(field, format!("must be in (0, 1000] mm, got {v}")));
            }
        }
        let k = self.bond_strength_scale;
        if k.is_nan() || k <= 0.0 {
            return Err(bad("bond_strength_scale", format!("must be > 0, got {k}")));
        }
        m = m.with_strength_scale(k);
        m.validate()?;
        Ok(TestParams {
            material: m,
            specimen: sp,
            strain_rate: self.strain_rate,
            strain_cap: self.strain_cap_pct / 100.0,
            ..TestParams::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_default_test() {
        let p = LabOptions::default().test_params(str::to_string).unwrap();
        let d = TestParams::default();
        assert_eq!(p.material, d.material);
        assert_eq!((p.strain_rate, p.strain_cap), (d.strain_rate, d.strain_cap));
        assert_eq!(p.specimen.radius, d.specimen.radius);
    }

    #[test]
    fn options_are_read_in_the_users_units() {
        let o = LabOptions {
            radius_mm: Some(10.0),
            bond_tensile_mpa: Some(50.0),
            bond_strength_scale: 2.0,
            seat_stress_mpa: Some(5.0),
            bond_radius_multiplier: Some((1.0, 1.0)),
            ..LabOptions::default()
        };
        let p = o.test_params(str::to_string).unwrap();
        assert_eq!((p.specimen.radius, p.specimen.height), (0.01, 0.02));
        assert_eq!(p.material.bond_tensile_strength, 100e6);
        assert_eq!(p.specimen.seat_stress, 5e6);
        assert_eq!(p.material.radius_multiplier_min, 1.0);
    }

    #[test]
    fn a_named_material_or_a_file() {
        let o = LabOptions {
            material: Some("table2".into()),
            ..LabOptions::default()
        };
        assert_eq!(
            o.test_params(str::to_string).unwrap().material,
            Material::default()
        );
        let dir = std::env::temp_dir().join(format!("sanding-labopt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("m.toml");
        std::fs::write(
            &f,
            "[run]\nname = \"x\"\n[material]\npreset = \"table2\"\nfriction = 0.5\n",
        )
        .unwrap();
        let o = LabOptions {
            material: Some(f.clone()),
            ..LabOptions::default()
        };
        let m = o.test_params(str::to_string).unwrap().material;
        assert_eq!(
            m,
            Material {
                friction: 0.5,
                ..Material::default()
            }
        );
        // A material written by to_toml reads back to itself.
        std::fs::write(&f, m.to_toml()).unwrap();
        assert_eq!(o.test_params(str::to_string).unwrap().material, m);
        let o = LabOptions {
            material: Some(dir.join("none.toml")),
            ..LabOptions::default()
        };
        assert!(o
            .test_params(str::to_string)
            .unwrap_err()
            .to_string()
            .contains("none.toml"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_bad_option_is_named_as_the_user_spelled_it() {
        let o = LabOptions {
            seat_stress_mpa: Some(0.0),
            ..LabOptions::default()
        };
        let cli = |f: &str| format!("--{}", f.replace('_', "-"));
        let e = o.test_params(cli).unwrap_err().to_string();
        assert_eq!(e, "--seat-stress-mpa must be in (0, 100] MPa, got 0");
        let o = LabOptions {
            bond_strength_scale: -1.0,
            ..LabOptions::default()
        };
        let e = o.test_params(str::to_string).unwrap_err().to_string();
        assert_eq!(e, "bond_strength_scale must be > 0, got -1");
    }
}
