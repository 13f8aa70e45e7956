//! `sanding analytical ...`: the Risnes, Kirsch and anisotropic elasto-plastic reference
//! solutions (docs/physics.md §7) in the
//! units people use (MPa, mm, deg, cP, Darcy, cm³/s). Parsing and printing only; the
//! physics is in `sanding::analytical`.
use anyhow::{bail, Result};
use clap::{Args, Subcommand, ValueEnum};
use sanding::analytical::records::{self, KirschMap};
use sanding::analytical::{
    short_number as num, AnalyticalError, AnisotropicInput, AnisotropicSolution, InputError,
    KirschInput, OuterStress, RisnesInput, UserArg,
};
use sanding::units::{CENTIPOISE, CM3_PER_S, DARCY, MM, MPA};
use serde_json::json;

/// Analytical solutions: Risnes et al. (1982), Kirsch, and the anisotropic elasto-plastic zone.
#[derive(Debug, Args)]
pub struct AnalyticalArgs {
    #[command(subcommand)]
    command: Option<AnalyticalCommand>,
}

#[derive(Debug, Subcommand)]
enum AnalyticalCommand {
    /// Risnes, Bratli & Horsrud (1982): thick-walled cylinder with radial flow and a
    /// Mohr–Coulomb plastic zone (paper Eq. 17–21). Defaults: paper Table 1, σ' = 60 MPa, dry.
    Risnes(RisnesArgs),
    /// Kirsch elastic stresses around the hole under σ_H ≠ σ_h, with the Mohr–Coulomb
    /// over-stress map (docs/physics.md §7.2–7.3). Stresses are effective.
    Kirsch(KirschArgs),
    /// The yielded zone around the hole under σ_H ≠ σ_h in a Mohr–Coulomb rock, after
    /// Detournay & Fairhurst (1987): depths along σ_h and σ_H, the outline r(θ) and whether the
    /// solution's conditions of validity hold (docs/physics.md §7.3). Stresses are effective, dry.
    Anisotropic(AnisotropicArgs),
}

/// Reading of `--sigma`.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum OuterStressArg {
    /// --sigma is the total radial stress at Ro.
    Total,
    /// --sigma is effective (as a DEM servo wall applies it): total = sigma + p0.
    Effective,
}

#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
struct RisnesArgs {
    /// Radial stress at the outer boundary σ (MPa), compression positive.
    #[arg(long, default_value_t = 60.0)]
    sigma: f64,
    /// Whether --sigma is a total or an effective stress.
    #[arg(long, value_enum, default_value_t = OuterStressArg::Effective)]
    outer_stress: OuterStressArg,
    /// Pore pressure at the outer boundary P0 (MPa).
    #[arg(long, default_value_t = 0.0)]
    p0: f64,
    /// Pore (borehole) pressure at the inner boundary Pi (MPa).
    #[arg(long, default_value_t = 0.0)]
    pi: f64,
    /// Cohesion c (MPa).
    #[arg(long, default_value_t = 4.3)]
    cohesion: f64,
    /// Friction angle φ [deg], in (0, 90). The failure angle α = 45° + φ/2 is derived.
    #[arg(long, default_value_t = 46.5)]
    friction_angle: f64,
    /// Poisson's ratio ν, in (−1, 0.5).
    #[arg(long, default_value_t = 0.2)]
    nu: f64,
    /// Biot coefficient β = 1 − Cr/Cb, in [0, 1].
    #[arg(long, default_value_t = 1.0)]
    beta: f64,
    /// Inner (borehole) radius Ri (mm).
    #[arg(long, default_value_t = 8.0)]
    ri: f64,
    /// Outer radius Ro (mm), greater than --ri.
    #[arg(long, default_value_t = 80.0)]
    ro: f64,
    /// Specimen height h (mm).
    #[arg(long, default_value_t = 15.0)]
    height: f64,
    /// Fluid viscosity μ [cP].
    #[arg(long, default_value_t = 1.0)]
    mu: f64,
    /// Permeability of the plastic zone k_c [Darcy].
    #[arg(long, default_value_t = 0.6)]
    k_plastic: f64,
    /// Permeability of the elastic zone k_e [Darcy].
    #[arg(long, default_value_t = 0.6)]
    k_elastic: f64,
    /// Number of log-spaced profile radii from Ri to Ro (Rc is added when the wall yields).
    #[arg(long, default_value_t = 25)]
    points: usize,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

/// The far field, the wall pressure, the hole and the strength of the Kirsch and the
/// anisotropic solutions.
#[derive(Debug, Args)]
struct HoleLoad {
    /// Maximum far-field effective horizontal stress σ_H (MPa) (θ = 0 direction).
    #[arg(
        long = "sigma-H",
        visible_alias = "sigma-h-max",
        default_value_t = 60.0
    )]
    sigma_big_h: f64,
    /// Minimum far-field effective horizontal stress σ_h (MPa) (θ = 90°).
    #[arg(
        long = "sigma-h",
        visible_alias = "sigma-h-min",
        default_value_t = 30.0
    )]
    sigma_small_h: f64,
    /// Effective pressure on the borehole wall Pw (MPa).
    #[arg(long, default_value_t = 0.0)]
    pw: f64,
    /// Hole radius a = Ri (mm).
    #[arg(long, visible_alias = "radius-mm", default_value_t = 8.0)]
    ri: f64,
    /// Cohesion c (MPa), positive.
    #[arg(long, default_value_t = 4.3)]
    cohesion: f64,
    /// Friction angle φ [deg], in (0, 90).
    #[arg(long, default_value_t = 46.5)]
    friction_angle: f64,
}

impl HoleLoad {
    /// The option that sets an input field, for error messages in the user's units.
    fn opt(&self, field: &str) -> Option<Opt> {
        let o = |name, unit, per_si, typed| {
            Some(Opt {
                name,
                unit,
                per_si,
                typed,
            })
        };
        match field {
            "sigma_h_max" => o("--sigma-H", "MPa", 1.0 / MPA, self.sigma_big_h),
            "sigma_h_min" => o("--sigma-h", "MPa", 1.0 / MPA, self.sigma_small_h),
            "pw" => o("--pw", "MPa", 1.0 / MPA, self.pw),
            "a" => o("--ri", "mm", 1.0 / MM, self.ri),
            "cohesion" => o("--cohesion", "MPa", 1.0 / MPA, self.cohesion),
            "friction_angle" => o(
                "--friction-angle",
                "deg",
                1f64.to_degrees(),
                self.friction_angle,
            ),
            _ => None,
        }
    }

    fn kirsch(&self) -> KirschInput {
        KirschInput {
            sigma_h_max: self.sigma_big_h * MPA,
            sigma_h_min: self.sigma_small_h * MPA,
            pw: self.pw * MPA,
            a: self.ri * MM,
            cohesion: self.cohesion * MPA,
            friction_angle: self.friction_angle.to_radians(),
        }
    }

    fn anisotropic(&self) -> AnisotropicInput {
        let k = self.kirsch();
        AnisotropicInput {
            sigma_h_max: k.sigma_h_max,
            sigma_h_min: k.sigma_h_min,
            pw: k.pw,
            a: k.a,
            cohesion: k.cohesion,
            friction_angle: k.friction_angle,
        }
    }

    fn inputs_json(&self) -> serde_json::Value {
        json!({
            "sigma_H_mpa": self.sigma_big_h, "sigma_h_mpa": self.sigma_small_h,
            "pw_mpa": self.pw, "ri_mm": self.ri, "cohesion_mpa": self.cohesion,
            "friction_angle_deg": self.friction_angle,
        })
    }
}

#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
struct KirschArgs {
    #[command(flatten)]
    hole: HoleLoad,
    /// Outer radius of the map (mm) (default 3 × --ri).
    #[arg(long)]
    r_max: Option<f64>,
    /// Number of radii in the map, evenly spaced from Ri to --r-max.
    #[arg(long, default_value_t = 21)]
    r_points: usize,
    /// Azimuth step of the map [deg]; θ runs from 0 (σ_H direction) to below 360.
    #[arg(long, default_value_t = 15.0)]
    theta_step: f64,
    /// Print one JSON object instead of CSV.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
struct AnisotropicArgs {
    #[command(flatten)]
    hole: HoleLoad,
    /// Number of azimuths of the outline table, evenly spaced over [0, 90] deg.
    #[arg(long, default_value_t = 7)]
    points: usize,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Outside the solution's conditions of validity, print the unchecked ("formal")
    /// numbers, labelled so, instead of failing.
    #[arg(long)]
    formal: bool,
}

pub fn run(args: AnalyticalArgs) -> Result<()> {
    match args.command {
        Some(AnalyticalCommand::Risnes(a)) => risnes(a),
        Some(AnalyticalCommand::Kirsch(a)) => kirsch(a),
        Some(AnalyticalCommand::Anisotropic(a)) => anisotropic(a),
        None => bail!(
            "choose a solution: `sanding analytical risnes`, `sanding analytical kirsch` or \
             `sanding analytical anisotropic` (see --help)"
        ),
    }
}

/// An input field as an option on the command line (for refusals in the user's units).
type Opt = UserArg;

/// Rephrases a library [`InputError`] in terms of the options and their units.
fn option_error(e: &InputError, opt: impl Fn(&str) -> Option<Opt>) -> anyhow::Error {
    anyhow::anyhow!(e.phrased(opt))
}

impl RisnesArgs {
    fn input(&self) -> RisnesInput {
        RisnesInput {
            sigma: self.sigma * MPA,
            outer_stress: match self.outer_stress {
                OuterStressArg::Total => OuterStress::Total,
                OuterStressArg::Effective => OuterStress::Effective,
            },
            p0: self.p0 * MPA,
            pi: self.pi * MPA,
            cohesion: self.cohesion * MPA,
            friction_angle: self.friction_angle.to_radians(),
            nu: self.nu,
            beta: self.beta,
            ri: self.ri * MM,
            ro: self.ro * MM,
            height: self.height * MM,
            mu: self.mu * CENTIPOISE,
            k_plastic: self.k_plastic * DARCY,
            k_elastic: self.k_elastic * DARCY,
        }
    }

    fn opt(&self, field: &str) -> Option<Opt> {
        let o = |name, unit, per_si, typed| {
            Some(Opt {
                name,
                unit,
                per_si,
                typed,
            })
        };
        match field {
            "sigma" => o("--sigma", "MPa", 1.0 / MPA, self.sigma),
            "p0" => o("--p0", "MPa", 1.0 / MPA, self.p0),
            "pi" => o("--pi", "MPa", 1.0 / MPA, self.pi),
            "cohesion" => o("--cohesion", "MPa", 1.0 / MPA, self.cohesion),
            "friction_angle" => o(
                "--friction-angle",
                "deg",
                1f64.to_degrees(),
                self.friction_angle,
            ),
            "nu" => o("--nu", "", 1.0, self.nu),
            "beta" => o("--beta", "", 1.0, self.beta),
            "ri" => o("--ri", "mm", 1.0 / MM, self.ri),
            "ro" => o("--ro", "mm", 1.0 / MM, self.ro),
            "height" => o("--height", "mm", 1.0 / MM, self.height),
            "mu" => o("--mu", "cP", 1.0 / CENTIPOISE, self.mu),
            "k_plastic" => o("--k-plastic", "D", 1.0 / DARCY, self.k_plastic),
            "k_elastic" => o("--k-elastic", "D", 1.0 / DARCY, self.k_elastic),
            _ => None,
        }
    }
}

/// The most points a closed-form profile or map is sampled at (a million keeps its CSV
/// within tens of megabytes).
const MAX_POINTS: usize = 1_000_000;

fn risnes(args: RisnesArgs) -> Result<()> {
    if !(2..=MAX_POINTS).contains(&args.points) {
        bail!(
            "--points must be in [2, {MAX_POINTS}] (got {})",
            args.points
        );
    }
    let input = args.input();
    let sol = match input.solve() {
        Ok(s) => s,
        Err(AnalyticalError::Input(e)) => return Err(option_error(&e, |f| args.opt(f))),
        Err(e) => return Err(e.into()),
    };
    let mc = input.strength();
    let prof = sol.profile(args.points);
    let r_mm: Vec<f64> = prof.r.iter().map(|r| r / MM).collect();
    let outer = match args.outer_stress {
        OuterStressArg::Total => "total",
        OuterStressArg::Effective => "effective",
    };
    if args.json {
        let out = records::risnes(
            &input,
            &sol,
            args.points,
            json!({
                "sigma_mpa": args.sigma, "outer_stress": outer, "p0_mpa": args.p0,
                "pi_mpa": args.pi, "cohesion_mpa": args.cohesion,
                "friction_angle_deg": args.friction_angle, "nu": args.nu, "beta": args.beta,
                "ri_mm": args.ri, "ro_mm": args.ro, "height_mm": args.height, "mu_cp": args.mu,
                "k_plastic_d": args.k_plastic, "k_elastic_d": args.k_elastic,
            }),
        );
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!("Risnes, Bratli & Horsrud (1982): thick-walled cylinder with radial flow");
    println!(
        "  sigma = {} MPa ({outer}) -> total sigma_r0 = {:.4} MPa;  C0 = {:.4} MPa, N = {:.4}, \
         alpha = {:.2} deg",
        num(args.sigma),
        sol.sigma_r0 / MPA,
        mc.ucs() / MPA,
        mc.n(),
        mc.failure_angle().to_degrees()
    );
    println!("  q                  = {:.4} cm3/s", sol.q / CM3_PER_S);
    println!("  Rc                 = {:.4} mm", sol.rc / MM);
    println!(
        "  plastic thickness  = {:.4} mm{}",
        sol.plastic_thickness() / MM,
        if sol.wall_yields() {
            ""
        } else {
            " (the wall does not yield)"
        }
    );
    println!("  Pc                 = {:.4} MPa", sol.pc / MPA);
    println!("  sigma_r(Rc)        = {:.4} MPa", sol.sigma_rc / MPA);
    println!(
        "  sigma_theta(Rc)    = {:.4} MPa",
        sol.sigma_theta(sol.rc) / MPA
    );
    if sol.warnings.is_empty() {
        println!("  warnings: none");
    } else {
        for w in &sol.warnings {
            println!("  warning: {w}");
        }
    }
    println!();
    println!(
        "{:>10} {:>12} {:>16} {:>10}  zone",
        "r_mm", "sigma_r_mpa", "sigma_theta_mpa", "p_mpa"
    );
    for (i, r) in prof.r.iter().enumerate() {
        let zone = if *r < sol.rc { "plastic" } else { "elastic" };
        println!(
            "{:>10.4} {:>12.4} {:>16.4} {:>10.4}  {zone}",
            r_mm[i],
            prof.sigma_r[i] / MPA,
            prof.sigma_theta[i] / MPA,
            prof.pressure[i] / MPA
        );
    }
    Ok(())
}

fn kirsch(args: KirschArgs) -> Result<()> {
    let input = args.hole.kirsch();
    input
        .validate()
        .map_err(|e| option_error(&e, |f| args.hole.opt(f)))?;
    let r_max = args.r_max.unwrap_or(3.0 * args.hole.ri);
    if !(r_max.is_finite() && r_max > args.hole.ri) {
        bail!(
            "--r-max must be greater than --ri (got --r-max {} mm, --ri {} mm)",
            num(r_max),
            num(args.hole.ri)
        );
    }
    if !(2..=MAX_POINTS).contains(&args.r_points) {
        bail!(
            "--r-points must be in [2, {MAX_POINTS}] (got {})",
            args.r_points
        );
    }
    if !(args.theta_step >= 1e-3 && args.theta_step <= 360.0) {
        bail!(
            "--theta-step must be in [0.001, 360] deg (got {} deg)",
            num(args.theta_step)
        );
    }
    let cells = (360.0 / args.theta_step).ceil() * args.r_points as f64;
    if cells > MAX_POINTS as f64 * 10.0 {
        bail!(
            "--r-points {} with --theta-step {} deg makes a map of {cells:.3e} points, more \
             than {:.0e}: take fewer radii or a coarser step",
            args.r_points,
            num(args.theta_step),
            MAX_POINTS as f64 * 10.0
        );
    }
    let mc = input.strength();
    // Depth per azimuth; ∞ (far field over-stressed) becomes JSON null / "inf" in CSV.
    let map = KirschMap::sample(&input, args.hole.ri, r_max, args.r_points, args.theta_step);
    let (theta_max, depth_max) = map.max_depth;
    if args.json {
        let out = records::kirsch(&input, &map, args.hole.inputs_json());
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "# Kirsch: sigma_H = {} MPa, sigma_h = {} MPa, pw = {} MPa, ri = {} mm; \
         C0 = {:.4} MPa, N = {:.4}; theta from the sigma_H direction",
        num(args.hole.sigma_big_h),
        num(args.hole.sigma_small_h),
        num(args.hole.pw),
        num(args.hole.ri),
        mc.ucs() / MPA,
        mc.n()
    );
    println!(
        "# max over-stressed depth: {:.4} mm at theta = {:.1} deg",
        depth_max / MM,
        theta_max.to_degrees()
    );
    println!("# over-stressed depth per azimuth (theta_deg: depth_mm):");
    for (t, d) in map.theta_deg.iter().zip(&map.depth_mm) {
        println!("#   {}: {:.4}", num(*t), d);
    }
    println!("r_mm,theta_deg,sigma_r_mpa,sigma_theta_mpa,tau_rtheta_mpa,overstress_mpa,failed");
    for (r, t, s, o) in &map.samples {
        println!(
            "{},{},{:.6},{:.6},{:.6},{:.6},{}",
            num(*r),
            num(*t),
            s.sigma_r / MPA,
            s.sigma_theta / MPA,
            s.tau_rtheta / MPA,
            o / MPA,
            *o >= 0.0
        );
    }
    Ok(())
}

/// JSON number or null for a non-finite value.
fn json_num(x: f64) -> serde_json::Value {
    if x.is_finite() {
        json!(x)
    } else {
        serde_json::Value::Null
    }
}

fn anisotropic(args: AnisotropicArgs) -> Result<()> {
    if !(2..=MAX_POINTS).contains(&args.points) {
        bail!(
            "--points must be in [2, {MAX_POINTS}] (got {})",
            args.points
        );
    }
    let input = args.hole.anisotropic();
    input
        .validate()
        .map_err(|e| option_error(&e, |f| args.hole.opt(f)))?;
    let mc = input.strength();
    // The interface without the checks, then the checks: outside the validity range the
    // formal numbers are still shown, labelled as such.
    let (formal, reason): (Option<AnisotropicSolution>, Option<String>) = match input.solve_formal()
    {
        Ok(sol) => {
            let why = sol.violations().first().map(|v| v.to_string());
            (Some(sol), why)
        }
        Err(AnalyticalError::Input(e)) => return Err(option_error(&e, |f| args.hole.opt(f))),
        Err(e) => (None, Some(e.to_string())),
    };
    let valid = reason.is_none();
    let kirsch = KirschInput {
        sigma_h_max: input.sigma_h_max,
        sigma_h_min: input.sigma_h_min,
        pw: input.pw,
        a: input.a,
        cohesion: input.cohesion,
        friction_angle: input.friction_angle,
    };
    let k_h = kirsch.overstressed_depth(std::f64::consts::FRAC_PI_2) / MM;
    let k_big = kirsch.overstressed_depth(0.0) / MM;
    if let (Some(why), false) = (&reason, args.formal) {
        bail!(
            "outside the validity of Detournay & Fairhurst (1987): {why}. The Kirsch elastic \
             over-stressed depth is {k_h:.4} mm along sigma_h and {k_big:.4} mm along sigma_H \
             (`sanding analytical kirsch`); --formal prints the unchecked numbers"
        );
    }
    let r_iso = input.isotropic_radius() / MM;
    let nan = f64::NAN;
    let (d_h, d_big, r_h, r_big, radius, resid) = match &formal {
        Some(s) => (
            s.depth_along_sigma_h_min() / MM,
            s.depth_along_sigma_h_max() / MM,
            s.radius_along_sigma_h_min() / MM,
            s.radius_along_sigma_h_max() / MM,
            s.radius / MM,
            s.boundary_residual,
        ),
        None => (nan, nan, nan, nan, nan, nan),
    };
    let table: Vec<(f64, f64)> = formal
        .as_ref()
        .map(|s| {
            s.outline_table(args.points)
                .into_iter()
                .map(|(t, r)| (t.to_degrees(), r / MM))
                .collect()
        })
        .unwrap_or_default();
    if args.json {
        let out = json!({
            "solution": "anisotropic",
            "source": "Detournay & Fairhurst (1987)",
            "inputs": args.hole.inputs_json(),
            "c0_mpa": mc.ucs() / MPA,
            "n": mc.n(),
            "valid": valid,
            "violation": reason,
            "depth_sigma_h_mm": json_num(d_h),
            "depth_sigma_H_mm": json_num(d_big),
            "r_sigma_h_mm": json_num(r_h),
            "r_sigma_H_mm": json_num(r_big),
            "map_radius_mm": json_num(radius),
            "boundary_residual": json_num(resid),
            "isotropic_radius_mm": json_num(r_iso),
            "kirsch_overstress_depth_sigma_h_mm": json_num(k_h),
            "kirsch_overstress_depth_sigma_H_mm": json_num(k_big),
            "outline": {
                "theta_deg": table.iter().map(|x| x.0).collect::<Vec<_>>(),
                "r_mm": table.iter().map(|x| x.1).collect::<Vec<_>>(),
                "depth_mm": table.iter().map(|x| x.1 - args.hole.ri).collect::<Vec<_>>(),
            },
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "Detournay & Fairhurst (1987): yielded zone around a hole under an anisotropic far field"
    );
    println!(
        "  sigma_H = {} MPa, sigma_h = {} MPa, pw = {} MPa, ri = {} mm;  C0 = {:.4} MPa, \
         N = {:.4}; theta from the sigma_H direction",
        num(args.hole.sigma_big_h),
        num(args.hole.sigma_small_h),
        num(args.hole.pw),
        num(args.hole.ri),
        mc.ucs() / MPA,
        mc.n()
    );
    let label = match &reason {
        None => {
            println!("  valid: yes");
            ""
        }
        Some(why) => {
            println!("  valid: NO: {why}");
            " (formal, outside validity: not a solution)"
        }
    };
    if formal.is_some() {
        println!("  depth along sigma_h (theta = 90 deg) = {d_h:.4} mm{label}");
        println!("  depth along sigma_H (theta = 0)      = {d_big:.4} mm{label}");
        println!("  boundary residual (relative)         = {resid:.1e}");
    }
    println!("  isotropic radius at the mean stress  = {r_iso:.4} mm (Risnes, Ro -> inf)");
    println!(
        "  Kirsch elastic over-stressed depth   = {k_h:.4} mm along sigma_h, {k_big:.4} mm \
         along sigma_H (elastic field, a different measure)"
    );
    if !table.is_empty() {
        println!();
        println!(
            "{:>10} {:>10} {:>10}{label}",
            "theta_deg", "r_mm", "depth_mm"
        );
        for (t, r) in &table {
            println!("{:>10.2} {:>10.4} {:>10.4}", t, r, r - args.hole.ri);
        }
    }
    Ok(())
}
