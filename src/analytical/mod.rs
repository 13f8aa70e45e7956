//! Analytical reference solutions (docs/physics.md §7): Risnes, Bratli & Horsrud (1982) for a borehole
//! in a thick-walled cylinder with radial Darcy flow and a Mohr–Coulomb plastic zone
//! ([`risnes`]), Kirsch's elastic solution for an anisotropic far field ([`kirsch`]), and the
//! elasto-plastic zone under an anisotropic far field after Detournay & Fairhurst (1987)
//! ([`anisotropic`]).
//!
//! These are first-class outputs (users check their DEM runs against them), so they stand
//! alone: no dependency on the DEM or the flow solver. SI units throughout (m, Pa, m², Pa·s,
//! angles in radians); stresses are **total and compression-positive** unless a name says
//! "effective" (docs/physics.md §0, conventions). Failure uses the Terzaghi effective stress σ' = σ − P.

pub mod anisotropic;
pub mod kirsch;
pub mod records;
pub mod risnes;
mod root;

pub use anisotropic::{AnisotropicInput, AnisotropicSolution, Violation};

/// The paper's Table 1 strength of Castlegate sandstone (c MPa, φ °), the strength its
/// analytical comparisons use.
pub const TABLE1_STRENGTH: (f64, f64) = (4.3, 46.5);
pub use kirsch::{KirschInput, PolarStress};
pub use risnes::{infinite_medium_no_flow, OuterStress, RisnesInput, RisnesSolution};

use std::fmt;

/// Mohr–Coulomb strength from cohesion and friction angle (docs/physics.md §7.1).
///
/// The failure angle is always derived, α = π/4 + φ/2: Table 1 of the paper prints
/// α = 61.5°, which contradicts φ = 46.5° (docs/physics.md §11.10) and would give a 7 mm plastic zone
/// instead of the paper's 2.6 mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MohrCoulomb {
    /// Cohesion c (Pa).
    pub cohesion: f64,
    /// Internal friction angle φ (rad).
    pub friction_angle: f64,
}

impl MohrCoulomb {
    /// Failure angle α = π/4 + φ/2 (rad).
    pub fn failure_angle(&self) -> f64 {
        std::f64::consts::FRAC_PI_4 + 0.5 * self.friction_angle
    }
    /// Passive coefficient N = tan²α = (1 + sin φ)/(1 − sin φ).
    pub fn n(&self) -> f64 {
        self.failure_angle().tan().powi(2)
    }
    /// Unconfined compressive strength C0 = 2 c tan α (Pa) (Eq. 17's "2c tanα").
    pub fn ucs(&self) -> f64 {
        2.0 * self.cohesion * self.failure_angle().tan()
    }
    /// Over-stress σ'1 − (C0 + N σ'3) (Pa) for effective principal stresses (σ'1 ≥ σ'3);
    /// ≥ 0 means the criterion is reached.
    pub fn overstress(&self, s1: f64, s3: f64) -> f64 {
        s1 - (self.ucs() + self.n() * s3)
    }
}

/// What an input must satisfy; used by [`InputError`] so that front ends can phrase the
/// message in their own units and option names.
#[derive(Debug, Clone, PartialEq)]
pub enum Constraint {
    /// Strictly positive and finite.
    Positive,
    /// Zero or positive, finite.
    NonNegative,
    /// Any finite number.
    Finite,
    /// Inside the open interval (lo, hi), in SI units.
    OpenInterval(f64, f64),
    /// Inside the closed interval [lo, hi], in SI units.
    ClosedInterval(f64, f64),
    /// Strictly greater than another field.
    GreaterThan {
        /// Name of the other field.
        other: &'static str,
        /// Its value (SI).
        other_value: f64,
    },
    /// An integer count of at least this much.
    AtLeast(f64),
    /// At least another field's value.
    AtLeastField {
        /// Name of the other field.
        other: &'static str,
        /// Its value (SI).
        other_value: f64,
    },
}

/// Bad input: which field, what it was (SI) and what it must satisfy.
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    /// Field name in the input struct (e.g. `"ro"`).
    pub field: &'static str,
    /// The offending value, in SI units.
    pub value: f64,
    /// What the value must satisfy.
    pub constraint: Constraint,
}

/// How an input field appears to the user (a command-line option or a keyword argument):
/// name, unit, the factor from SI to that unit, and the value as typed.
#[derive(Clone, Copy, Debug)]
pub struct UserArg {
    pub name: &'static str,
    pub unit: &'static str,
    pub per_si: f64,
    pub typed: f64,
}

/// A number as messages print it: at most nine decimals, no float noise such as
/// 1.0000000000000002; very large or small magnitudes in exponent form.
pub fn short_number(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x != 0.0 && !(1e-6..1e9).contains(&x.abs()) {
        return format!("{x:e}");
    }
    let s = format!("{x:.9}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

impl InputError {
    /// The error in the user's terms: `arg` names each field as the user set it (`None`:
    /// the field's own name and SI value, as [`fmt::Display`] gives them). The command line
    /// and the Python bindings phrase their refusals with it.
    pub fn phrased(&self, arg: impl Fn(&str) -> Option<UserArg>) -> String {
        let num = short_number;
        let Some(a) = arg(self.field) else {
            return self.to_string();
        };
        let with_unit = |v: f64, unit: &str| {
            if unit.is_empty() {
                num(v)
            } else {
                format!("{} {unit}", num(v))
            }
        };
        let got = with_unit(a.typed, a.unit);
        let range = |lo: f64, hi: f64, l: char, r: char| {
            let u = if a.unit.is_empty() {
                String::new()
            } else {
                format!(" {}", a.unit)
            };
            format!("{l}{}, {}{r}{u}", num(lo * a.per_si), num(hi * a.per_si))
        };
        let relative = |other: &str, rel: &str| match arg(other) {
            Some(p) => format!(
                "{} must be {rel} {} (got {} {got}, {} {})",
                a.name,
                p.name,
                a.name,
                p.name,
                with_unit(p.typed, p.unit)
            ),
            None => format!("{} must be {rel} {other} (got {got})", a.name),
        };
        let signed = matches!(
            self.constraint,
            Constraint::Positive | Constraint::NonNegative
        );
        if signed && a.typed.is_finite() && a.typed > 0.0 {
            // Of the right sign as typed, so it failed by overflowing in SI units.
            return format!("{} is too large (got {got})", a.name);
        }
        match &self.constraint {
            Constraint::Positive => format!("{} must be positive (got {got})", a.name),
            Constraint::NonNegative => format!("{} must be zero or positive (got {got})", a.name),
            Constraint::Finite => format!("{} must be a finite number (got {got})", a.name),
            Constraint::OpenInterval(lo, hi) => {
                format!(
                    "{} must be in {} (got {got})",
                    a.name,
                    range(*lo, *hi, '(', ')')
                )
            }
            Constraint::ClosedInterval(lo, hi) => {
                format!(
                    "{} must be in {} (got {got})",
                    a.name,
                    range(*lo, *hi, '[', ']')
                )
            }
            Constraint::GreaterThan { other, .. } => relative(other, "greater than"),
            Constraint::AtLeast(m) => {
                format!("{} must be at least {} (got {got})", a.name, num(*m))
            }
            Constraint::AtLeastField { other, .. } => relative(other, "at least"),
        }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (name, v) = (self.field, self.value);
        match &self.constraint {
            Constraint::Positive => write!(f, "{name} must be positive (got {v})"),
            Constraint::NonNegative => write!(f, "{name} must be zero or positive (got {v})"),
            Constraint::Finite => write!(f, "{name} must be a finite number (got {v})"),
            Constraint::OpenInterval(lo, hi) => {
                write!(
                    f,
                    "{name} must lie in the open interval ({lo}, {hi}) (got {v})"
                )
            }
            Constraint::ClosedInterval(lo, hi) => {
                write!(f, "{name} must lie in [{lo}, {hi}] (got {v})")
            }
            Constraint::GreaterThan { other, other_value } => write!(
                f,
                "{name} must be greater than {other} (got {name} = {v}, {other} = {other_value})"
            ),
            Constraint::AtLeast(m) => write!(f, "{name} must be at least {m} (got {v})"),
            Constraint::AtLeastField { other, other_value } => write!(
                f,
                "{name} must be at least {other} (got {name} = {v}, {other} = {other_value})"
            ),
        }
    }
}

impl std::error::Error for InputError {}

/// Errors of the analytical solutions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalyticalError {
    /// An input is out of its allowed range.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The yield condition holds all the way to the outer boundary, so there is no elastic
    /// zone and Eq. 20–21 do not apply.
    #[error(
        "the plastic zone reaches the outer boundary (no plastic radius in (Ri, Ro)): \
         the outer stress is too high for this cylinder"
    )]
    WholeSampleYields,
    /// Risnes et al.'s stability limit: the flow term B = μq/(2πh k_c) exceeds C0, the
    /// effective radial stress in the would-be plastic zone is tensile and Eq. 17–18 admit
    /// no plastic radius; the wall fails in tension (sand is produced).
    #[error(
        "tension failure at the wall (Risnes et al. 1982 stability limit): \
         B = μq/(2πh k_c) = {b_mpa:.4} MPa exceeds C0 = 2c tanα = {c0_mpa:.4} MPa, \
         so no stable plastic zone exists; lower the drawdown P0 − Pi"
    )]
    TensionFailure {
        /// B at the wall (MPa).
        b_mpa: f64,
        /// UCS C0 (MPa).
        c0_mpa: f64,
    },
    /// The anisotropic solution's conditions of validity are not met (docs/physics.md §7.3).
    #[error("outside the solution's validity: {0}")]
    OutsideValidity(anisotropic::Violation),
    /// The interface equations of the anisotropic solution have no solution that the
    /// continuation in the deviator can reach.
    #[error(
        "the interface equations of the anisotropic solution have no solution for a far-field \
         deviator (sigma'_H - sigma'_h)/2 = {deviator_mpa:.4} MPa: it is too large"
    )]
    AnisotropicNoInterface {
        /// S = (σ'_H − σ'_h)/2 (MPa).
        deviator_mpa: f64,
    },
}

pub(crate) fn check_positive(field: &'static str, value: f64) -> Result<(), InputError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(InputError {
            field,
            value,
            constraint: Constraint::Positive,
        })
    }
}

pub(crate) fn check_non_negative(field: &'static str, value: f64) -> Result<(), InputError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(InputError {
            field,
            value,
            constraint: Constraint::NonNegative,
        })
    }
}

pub(crate) fn check_open(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
) -> Result<(), InputError> {
    if value > lo && value < hi {
        Ok(())
    } else {
        Err(InputError {
            field,
            value,
            constraint: Constraint::OpenInterval(lo, hi),
        })
    }
}

pub(crate) fn check_closed(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
) -> Result<(), InputError> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(InputError {
            field,
            value,
            constraint: Constraint::ClosedInterval(lo, hi),
        })
    }
}

/// Friction angle φ must be in (0, π/2): φ = 0 makes γ = 0 (Eq. 17 divides by γ) and
/// φ = 90° makes N infinite.
pub(crate) fn check_friction_angle(field: &'static str, value: f64) -> Result<(), InputError> {
    check_open(field, value, 0.0, std::f64::consts::FRAC_PI_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_strength_matches_spec() {
        // docs/physics.md §7.1: α = 68.25°, N = 6.283, C0 = 21.56 MPa for c = 4.3 MPa, φ = 46.5°.
        let mc = MohrCoulomb {
            cohesion: 4.3e6,
            friction_angle: 46.5f64.to_radians(),
        };
        assert!((mc.failure_angle().to_degrees() - 68.25).abs() < 1e-12);
        let s = mc.friction_angle.sin();
        assert!((mc.n() - (1.0 + s) / (1.0 - s)).abs() < 1e-12);
        assert_eq!((mc.n() * 1000.0).round(), 6283.0); // spec: N = 6.283
        assert!((mc.ucs() / 1e6 - 21.56).abs() < 0.01);
    }
}
