//! Risnes, Bratli & Horsrud (1982): a borehole in a thick-walled cylinder (TWC) under
//! axisymmetric plane strain, with steady radial Darcy flow and a Mohr–Coulomb plastic zone
//! around the hole (paper §3.1, Eq. 17–21; docs/physics.md §7.1).
//!
//! Zones: plastic for Ri ≤ r ≤ Rc (Eq. 17–18), elastic for Rc ≤ r ≤ Ro (Eq. 20–21). The
//! plastic radius Rc is the root of "σ_θ is continuous at Rc", which, because σ_r is
//! continuous by construction and the plastic σ_θ satisfies the yield condition, is the same
//! as "the elastic stress state just reaches yield at Rc" (docs/physics.md §7.1's f(Rc)).
//!
//! **(choice) effective stress.** Eq. 17–18 contain no β: they are the plastic solution for
//! the Terzaghi effective stress σ' = σ − P. To keep σ_θ continuous at Rc for any β, the
//! yield condition used to find Rc is also written with σ − P. β (Biot) enters only the
//! poroelastic term of Eq. 20–21, as in Risnes et al. For β = 1 (Table 1) this is exactly
//! docs/physics.md §7.1's f(Rc); for β ≠ 1 the literal `σ − βPc` form would make σ_θ jump at Rc.

use super::root::brent;
use super::{
    check_closed, check_friction_angle, check_non_negative, check_open, check_positive,
    AnalyticalError, Constraint, InputError, MohrCoulomb,
};
use crate::units::{CENTIPOISE, DARCY, MM, MPA};
use std::f64::consts::PI;

/// How to read [`RisnesInput::sigma`], the stress applied at the outer boundary
/// (docs/physics.md §7.1 "Boundary stress", an ambiguity of the paper, §11.17).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OuterStress {
    /// `sigma` is a total stress: σ_r0 = σ.
    Total,
    /// `sigma` is an effective stress, as the DEM's servo wall applies: σ_r0 = σ + P0.
    #[default]
    Effective,
}

/// Inputs of the Risnes solution, SI units. `Default` is the paper's Table 1 with
/// σ = 60 MPa effective and no flow (P0 = Pi = 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RisnesInput {
    /// Radial stress applied at Ro (Pa), compression positive; see `outer_stress`.
    pub sigma: f64,
    /// Whether `sigma` is total or effective.
    pub outer_stress: OuterStress,
    /// Pore pressure at Ro (Pa).
    pub p0: f64,
    /// Pore (= borehole) pressure at Ri (Pa).
    pub pi: f64,
    /// Cohesion c (Pa).
    pub cohesion: f64,
    /// Friction angle φ (rad); α = π/4 + φ/2 is derived (never Table 1's 61.5°).
    pub friction_angle: f64,
    /// Poisson's ratio ν, in (−1, 0.5).
    pub nu: f64,
    /// Biot coefficient β = 1 − C_r/C_b, in [0, 1].
    pub beta: f64,
    /// Inner (borehole) radius Ri (m).
    pub ri: f64,
    /// Outer radius Ro (m).
    pub ro: f64,
    /// Specimen height h (m) (the flow rate is per this height).
    pub height: f64,
    /// Fluid viscosity μ (Pa·s).
    pub mu: f64,
    /// Permeability of the plastic zone k_c (m²).
    pub k_plastic: f64,
    /// Permeability of the elastic zone k_e (m²).
    pub k_elastic: f64,
}

impl Default for RisnesInput {
    fn default() -> Self {
        Self {
            sigma: 60.0 * MPA,
            outer_stress: OuterStress::Effective,
            p0: 0.0,
            pi: 0.0,
            cohesion: 4.3 * MPA,
            friction_angle: 46.5f64.to_radians(),
            nu: 0.2,
            beta: 1.0,
            ri: 8.0 * MM,
            ro: 80.0 * MM,
            height: 15.0 * MM,
            mu: CENTIPOISE,
            k_plastic: 0.6 * DARCY,
            k_elastic: 0.6 * DARCY,
        }
    }
}

/// Intermediate quantities for one trial plastic radius: with k_c ≠ k_e the flow rate
/// depends on Rc, so every trial recomputes q, B, Pc and σ_rc consistently.
#[derive(Debug, Clone, Copy)]
struct Trial {
    rc: f64,
    q: f64,
    b: f64,
    pc: f64,
    sigma_rc: f64,
}

impl RisnesInput {
    /// Checks every field; the error names the field and its allowed range. Stresses are
    /// compression-positive and pressures absolute, so a negative one (a tensile far field,
    /// a suction) lies outside the solution's premises and is refused.
    pub fn validate(&self) -> Result<(), InputError> {
        check_non_negative("sigma", self.sigma)?;
        check_non_negative("p0", self.p0)?;
        check_non_negative("pi", self.pi)?;
        check_non_negative("cohesion", self.cohesion)?;
        check_friction_angle("friction_angle", self.friction_angle)?;
        check_open("nu", self.nu, -1.0, 0.5)?;
        check_closed("beta", self.beta, 0.0, 1.0)?;
        check_positive("ri", self.ri)?;
        check_positive("ro", self.ro)?;
        if self.ro <= self.ri {
            return Err(InputError {
                field: "ro",
                value: self.ro,
                constraint: Constraint::GreaterThan {
                    other: "ri",
                    other_value: self.ri,
                },
            });
        }
        check_positive("height", self.height)?;
        check_positive("mu", self.mu)?;
        check_positive("k_plastic", self.k_plastic)?;
        check_positive("k_elastic", self.k_elastic)?;
        Ok(())
    }

    /// Mohr–Coulomb strength of the rock.
    pub fn strength(&self) -> MohrCoulomb {
        MohrCoulomb {
            cohesion: self.cohesion,
            friction_angle: self.friction_angle,
        }
    }

    /// Total radial stress at Ro, σ_r0 (docs/physics.md §7.1 "Boundary stress").
    pub fn sigma_r0(&self) -> f64 {
        match self.outer_stress {
            OuterStress::Total => self.sigma,
            OuterStress::Effective => self.sigma + self.p0,
        }
    }

    /// Poroelastic factor η = β(1 − 2ν)/(2(1 − ν)) of Eq. 20–21.
    fn eta(&self) -> f64 {
        self.beta * (1.0 - 2.0 * self.nu) / (2.0 * (1.0 - self.nu))
    }

    /// Flow rate with the two zones in series (plastic k_c, elastic k_e); reduces to Eq. 19
    /// when k_c = k_e. Positive for flow towards the hole.
    fn flow_rate(&self, rc: f64) -> f64 {
        let resistance =
            (rc / self.ri).ln() / self.k_plastic + (self.ro / rc).ln() / self.k_elastic;
        2.0 * PI * self.height * (self.p0 - self.pi) / (self.mu * resistance)
    }

    fn trial(&self, rc: f64) -> Trial {
        let q = self.flow_rate(rc);
        let b = self.mu * q / (2.0 * PI * self.height * self.k_plastic);
        let pc = self.pi + b * (rc / self.ri).ln();
        let (sigma_rc, _) = plastic_stress(self, b, rc);
        Trial {
            rc,
            q,
            b,
            pc,
            sigma_rc,
        }
    }

    /// σ_θ,elastic(Rc) − σ_θ,plastic(Rc) = σ'_θ,el(Rc) − (C0 + N σ'_rc): > 0 means the
    /// elastic solution would exceed yield at Rc, so the plastic zone must grow.
    fn yield_mismatch(&self, rc: f64) -> f64 {
        let t = self.trial(rc);
        let (_, st_el) = elastic_stress(self, &t, rc);
        let (_, st_pl) = plastic_stress(self, t.b, rc);
        st_el - st_pl
    }

    /// Solves for Rc, q and the stress field.
    pub fn solve(&self) -> Result<RisnesSolution, AnalyticalError> {
        self.validate()?;
        let (ri, ro) = (self.ri, self.ro);
        let rc = if self.yield_mismatch(ri) <= 0.0 {
            ri
        } else {
            // Scan outwards (log-spaced) for the first sign change, then refine with Brent.
            // The first one is the physical root: the plastic zone grows from the wall.
            // Stop just short of Ro, where Eq. 20–21 degenerate (K → ∞, ln(Ro/Rc) → 0).
            let top = ro * (1.0 - 1e-9);
            let n = 400;
            let mut lo = ri;
            let mut found = None;
            for i in 1..=n {
                let r = ri * (top / ri).powf(i as f64 / n as f64);
                let f = self.yield_mismatch(r);
                if f <= 0.0 || f.is_nan() {
                    found = Some((lo, r));
                    break;
                }
                lo = r;
            }
            let no_root = || {
                let c0 = self.strength().ucs();
                let b = self.trial(ri * (top / ri).powf(1.0 / n as f64)).b;
                if b > c0 {
                    AnalyticalError::TensionFailure {
                        b_mpa: b / MPA,
                        c0_mpa: c0 / MPA,
                    }
                } else {
                    AnalyticalError::WholeSampleYields
                }
            };
            let (a, b) = found.ok_or_else(no_root)?;
            brent(|r| self.yield_mismatch(r), a, b, 1e-14 * ri, 200)
                .ok_or(AnalyticalError::WholeSampleYields)?
        };
        let t = self.trial(rc);
        let mut sol = RisnesSolution {
            input: *self,
            sigma_r0: self.sigma_r0(),
            q: t.q,
            rc,
            pc: t.pc,
            sigma_rc: t.sigma_rc,
            b: t.b,
            warnings: Vec::new(),
        };
        sol.warnings = sol.tension_warnings();
        Ok(sol)
    }
}

/// Eq. 17–18 with B = μq/(2πh k_c): total (σ_r, σ_θ) in the plastic zone.
fn plastic_stress(inp: &RisnesInput, b: f64, r: f64) -> (f64, f64) {
    let mc = inp.strength();
    let (c0, gamma) = (mc.ucs(), mc.n() - 1.0);
    let x = r / inp.ri;
    let lnx = x.ln();
    let xg = x.powf(gamma);
    let a = (c0 - b) / gamma;
    let sr = inp.pi + b * lnx + a * (xg - 1.0);
    let st = inp.pi + b * (1.0 + lnx) + a * ((gamma + 1.0) * xg - 1.0);
    (sr, st)
}

/// Eq. 20–21: total (σ_r, σ_θ) in the elastic zone for a given plastic-zone state.
fn elastic_stress(inp: &RisnesInput, t: &Trial, r: f64) -> (f64, f64) {
    let (ro, rc) = (inp.ro, t.rc);
    let sr0 = inp.sigma_r0();
    let k = rc * rc / (ro * ro - rc * rc);
    let l = (ro / rc).ln();
    let y = (ro / r).powi(2);
    let lr = (ro / r).ln();
    let dp = (inp.p0 - t.pc) * inp.eta();
    let sr = sr0 + (sr0 - t.sigma_rc) * k * (1.0 - y) - dp * (k * (1.0 - y) + lr / l);
    let st = sr0 + (sr0 - t.sigma_rc) * k * (1.0 + y) - dp * (k * (1.0 + y) + (lr - 1.0) / l);
    (sr, st)
}

/// The solved Risnes field. Stresses are total and compression-positive (Pa); lengths (m).
#[derive(Debug, Clone, PartialEq)]
pub struct RisnesSolution {
    /// The inputs this was solved for.
    pub input: RisnesInput,
    /// Total radial stress applied at Ro (Pa).
    pub sigma_r0: f64,
    /// Flow rate through the height h [m³/s], positive towards the hole.
    pub q: f64,
    /// Plastic radius Rc (m) (= Ri when the wall does not yield).
    pub rc: f64,
    /// Pore pressure at Rc (Pa).
    pub pc: f64,
    /// Total radial stress at Rc (Pa).
    pub sigma_rc: f64,
    /// B = μq/(2πh k_c) (Pa): the plastic-zone pressure gradient is B/r.
    pub b: f64,
    /// Human-readable warnings (tension failure at the wall); the library never prints.
    pub warnings: Vec<String>,
}

impl RisnesSolution {
    /// Rc − Ri (m).
    pub fn plastic_thickness(&self) -> f64 {
        self.rc - self.input.ri
    }

    /// Whether the wall yields (Rc > Ri).
    pub fn wall_yields(&self) -> bool {
        self.rc > self.input.ri
    }

    fn trial(&self) -> Trial {
        Trial {
            rc: self.rc,
            q: self.q,
            b: self.b,
            pc: self.pc,
            sigma_rc: self.sigma_rc,
        }
    }

    fn in_range(&self, r: f64) -> bool {
        let eps = 1e-12;
        r >= self.input.ri * (1.0 - eps) && r <= self.input.ro * (1.0 + eps)
    }

    /// (σ_r, σ_θ) at r; NaN outside [Ri, Ro].
    pub fn stress(&self, r: f64) -> (f64, f64) {
        if !self.in_range(r) {
            return (f64::NAN, f64::NAN);
        }
        if r < self.rc {
            plastic_stress(&self.input, self.b, r)
        } else {
            elastic_stress(&self.input, &self.trial(), r)
        }
    }

    /// Total radial stress σ_r(r) (Pa) (Eq. 17 / Eq. 20); NaN outside [Ri, Ro].
    pub fn sigma_r(&self, r: f64) -> f64 {
        self.stress(r).0
    }

    /// Total tangential stress σ_θ(r) (Pa) (Eq. 18 / Eq. 21); NaN outside [Ri, Ro].
    pub fn sigma_theta(&self, r: f64) -> f64 {
        self.stress(r).1
    }

    /// Pore pressure P(r) (Pa): logarithmic in each zone, continuous at Rc; NaN outside.
    pub fn pressure(&self, r: f64) -> f64 {
        if !self.in_range(r) {
            return f64::NAN;
        }
        let inp = &self.input;
        if r < self.rc {
            inp.pi + self.b * (r / inp.ri).ln()
        } else {
            self.pc + (inp.p0 - self.pc) * (r / self.rc).ln() / (inp.ro / self.rc).ln()
        }
    }

    /// Stability checks at the wall (Risnes et al. 1982's limit), as warnings.
    ///
    /// σ'_r(Ri) = Pi − Pi = 0 always, so the effective radial stress just behind the wall is
    /// tensile iff its gradient is negative. By radial equilibrium dσ_r/dr = (σ_θ − σ_r)/r,
    /// so dσ'_r/dr(Ri⁺) = (σ'_θ(Ri) − Ri·dP/dr(Ri⁺))/Ri. In the plastic case this is
    /// (C0 − B)/Ri: the wall is stable only while B = μq/(2πh k_c) ≤ C0 = 2c tanα. We
    /// also warn when the hoop effective stress σ'_θ(Ri) itself is tensile (e.g. Pi > P0).
    /// Tensile strength is taken as zero (no tension cut-off is given by the paper), and a
    /// further warning reports any tensile effective stress elsewhere in Ri < r ≤ Ro
    /// (e.g. a total outer stress below P0).
    fn tension_warnings(&self) -> Vec<String> {
        let inp = &self.input;
        let ri = inp.ri;
        let mut w = Vec::new();
        let st_eff = self.sigma_theta(ri) - inp.pi;
        // Pressure gradient just outside the wall, in whichever zone touches it.
        let dpdr = if self.wall_yields() {
            self.b / ri
        } else {
            // Rc = Ri and Pc = Pi: one logarithmic profile from Ri to Ro.
            (inp.p0 - inp.pi) / (ri * (inp.ro / ri).ln())
        };
        let grad = (st_eff - ri * dpdr) / ri;
        if grad < 0.0 {
            let extra = if self.wall_yields() {
                format!(
                    " (B = μq/(2πh k_c) = {:.4} MPa exceeds C0 = 2c tanα = {:.4} MPa)",
                    self.b / MPA,
                    inp.strength().ucs() / MPA
                )
            } else {
                String::new()
            };
            w.push(format!(
                "tension failure at the wall: the effective radial stress decreases into the \
                 rock (dσ'_r/dr = {:.4} MPa/mm at Ri){extra}, so σ'_r is tensile just behind \
                 the wall; Risnes et al. (1982) stability limit exceeded, the solution is not \
                 physical",
                grad / MPA * MM
            ));
        }
        if st_eff < 0.0 {
            w.push(format!(
                "tension failure at the wall: effective hoop stress σ'_θ(Ri) = {:.4} MPa < 0",
                st_eff / MPA
            ));
        }
        // Elsewhere: the most tensile effective stress in the specimen, if any.
        let n = 400;
        let (mut worst, mut at) = (0.0f64, ri);
        for i in 1..=n {
            let r = ri * (inp.ro / ri).powf(i as f64 / n as f64);
            let (sr, st) = self.stress(r);
            let p = self.pressure(r);
            let m = (sr - p).min(st - p);
            if m < worst {
                (worst, at) = (m, r);
            }
        }
        if worst < 0.0 {
            w.push(format!(
                "tensile effective stress inside the specimen: min(σ'_r, σ'_θ) = {:.4} MPa at \
                 r = {:.4} mm (zero tensile strength assumed)",
                worst / MPA,
                at / MM
            ));
        }
        w
    }

    /// A profile on `points` log-spaced radii from Ri to Ro, plus Rc when the wall yields
    /// (σ_θ peaks there). Log spacing resolves the wall region where the gradients are.
    pub fn profile(&self, points: usize) -> Profile {
        let (ri, ro) = (self.input.ri, self.input.ro);
        let n = points.max(2);
        let mut r: Vec<f64> = (0..n)
            .map(|i| ri * (ro / ri).powf(i as f64 / (n - 1) as f64))
            .collect();
        r[n - 1] = ro;
        if self.wall_yields() && !r.iter().any(|&x| (x - self.rc).abs() <= 1e-12 * ro) {
            let at = r.partition_point(|&x| x < self.rc);
            r.insert(at, self.rc);
        }
        let mut p = Profile::default();
        for &x in &r {
            let (sr, st) = self.stress(x);
            p.r.push(x);
            p.sigma_r.push(sr);
            p.sigma_theta.push(st);
            p.pressure.push(self.pressure(x));
        }
        p
    }
}

/// σ_r, σ_θ and P sampled on a radial grid (SI units).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// Radius (m).
    pub r: Vec<f64>,
    /// Total radial stress (Pa).
    pub sigma_r: Vec<f64>,
    /// Total tangential stress (Pa).
    pub sigma_theta: Vec<f64>,
    /// Pore pressure (Pa).
    pub pressure: Vec<f64>,
}

/// Closed form for an infinite medium without flow (docs/physics.md §7.1): returns (Rc, σ'_rc) for an
/// effective far-field stress σ'_0 and a hole of radius Ri with zero effective wall stress.
///
/// Elastic zone σ'_r = σ0 − (σ0 − σ'_rc)(Rc/r)², σ'_θ = σ0 + (σ0 − σ'_rc)(Rc/r)²; yield at Rc
/// gives σ'_rc = (2σ0 − C0)/(γ + 2); Eq. 17 with B = 0 then gives
/// Rc = Ri (1 + γ σ'_rc / C0)^{1/γ}. No yield (Rc = Ri, σ'_rc = 0) when 2σ0 ≤ C0.
pub fn infinite_medium_no_flow(sigma0: f64, strength: MohrCoulomb, ri: f64) -> (f64, f64) {
    let c0 = strength.ucs();
    let gamma = strength.n() - 1.0;
    let src = (2.0 * sigma0 - c0) / (gamma + 2.0);
    if src <= 0.0 {
        return (ri, 0.0);
    }
    (ri * (1.0 + gamma * src / c0).powf(1.0 / gamma), src)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_table1() {
        let d = RisnesInput::default();
        assert!(d.validate().is_ok());
        assert_eq!(d.outer_stress, OuterStress::Effective);
        assert!((d.strength().failure_angle().to_degrees() - 68.25).abs() < 1e-9);
    }

    #[test]
    fn no_yield_at_low_stress() {
        // 2σ0 < C0 ⇒ elastic wall even in the finite cylinder.
        let s = RisnesInput {
            sigma: 5.0 * MPA,
            ..Default::default()
        }
        .solve()
        .unwrap();
        assert_eq!(s.rc, s.input.ri);
        assert!(s.warnings.is_empty());
        // Lamé hoop stress at the wall of a thick cylinder: 2σ Ro²/(Ro² − Ri²).
        let (ri, ro) = (s.input.ri, s.input.ro);
        let lame = 2.0 * 5.0 * MPA * ro * ro / (ro * ro - ri * ri);
        assert!((s.sigma_theta(ri) - lame).abs() < 1e-6 * lame);
    }

    #[test]
    fn strong_flow_warns_tension() {
        // With k_c = k_e, B = (P0 − Pi)/ln(Ro/Ri) > C0 = 21.56 MPa needs P0 > 49.7 MPa.
        let s = RisnesInput {
            p0: 55.0 * MPA,
            ..Default::default()
        }
        .solve();
        assert!(
            matches!(s, Err(AnalyticalError::TensionFailure { .. })),
            "{s:?}"
        );
        // Total outer stress 5 MPa with P0 = 20 MPa: the wall stays elastic but the
        // effective hoop stress at the wall is tensile.
        let s = RisnesInput {
            sigma: 5.0 * MPA,
            outer_stress: OuterStress::Total,
            p0: 20.0 * MPA,
            ..Default::default()
        }
        .solve()
        .unwrap();
        assert!(!s.wall_yields());
        assert!(s.sigma_theta(s.input.ri) - s.input.pi < 0.0);
        assert!(s.warnings.iter().any(|w| w.contains("tension")), "{s:?}");
        // Table 1 at 10 MPa is stable: B < C0.
        let s = RisnesInput {
            p0: 10.0 * MPA,
            ..Default::default()
        }
        .solve()
        .unwrap();
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    }

    #[test]
    fn outside_range_is_nan() {
        let s = RisnesInput::default().solve().unwrap();
        assert!(s.sigma_r(0.5 * s.input.ri).is_nan());
        assert!(s.pressure(2.0 * s.input.ro).is_nan());
    }
}
