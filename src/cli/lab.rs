//! `sanding lab`: the virtual laboratory — UCS and triaxial tests, the
//! Mohr–Coulomb envelope and the calibration of micro-properties.
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use sanding::lab::{
    calibrate, compression_test, envelope, prepare, specimen_report, CalParam, CalibrateParams,
    LabOptions, MohrFigure, Targets, TestParams,
};
use sanding::output::plot::Figure;

#[derive(Debug, Args)]
pub struct LabArgs {
    #[command(subcommand)]
    test: LabCommand,
}

#[derive(Debug, Subcommand)]
enum LabCommand {
    /// Unconfined compression: the cylinder wall is moved away, the platens close at a
    /// constant strain rate until the stress drops below 70 % of its peak.
    Ucs(Common),
    /// Triaxial compression at --confining MPa held by a servo cylinder wall.
    Triaxial(Triaxial),
    /// Tests at several confinements, a Mohr–Coulomb fit (c, φ) and a Mohr-circle plot.
    Envelope(EnvelopeArgs),
    /// The bonded specimen a test starts from, without loading it: porosity, coordination,
    /// the share of balls without a bond, and that share at the wall of a hole on the axis.
    ///
    /// JSON keys: balls, specimen_radius_mm, specimen_height_mm, porosity, coordination,
    /// bonds_installed, unbonded_share, contact_free_share (balls touching no ball or wall),
    /// floater_share (balls with fewer than three contacts, an intact bond counting as one),
    /// floater_elimination (with --eliminate-floaters only: rounds, before, after, grown,
    /// largest_growth, steps),
    /// hole_radius_mm, hole_removed (balls whose centres lie
    /// in the hole, taken out with their bonds as drilling takes them, without stepping),
    /// hole_wall_band_mm (2 r_max), hole_wall_balls (balls left within the band of the
    /// wall), hole_wall_unbonded_share (of those, the share without a bond), seed, build.
    Specimen(SpecimenArgs),
    /// Search the micro-properties that reproduce target macro-properties and write them as
    /// a scenario `[material]` fragment.
    ///
    /// With --seeds or --seed-list, each evaluation tests every seed's packing and compares
    /// the means with the targets; the record keeps each seed's figures (per_seed).
    Calibrate(CalibrateArgs),
}

/// Options shared by every lab command.
#[derive(Debug, Args)]
struct Common {
    /// Small specimen (R = 6 mm, h = 12 mm, ~260 balls): runs in seconds, coarse figures.
    /// Default: a 1-inch plug Ø 25 × 50 mm (~4,800 balls).
    #[arg(long)]
    small: bool,
    /// Specimen radius (mm), overriding --small / the default.
    #[arg(long, value_name = "MM")]
    radius_mm: Option<f64>,
    /// Specimen height (mm); default twice the radius for --radius-mm.
    #[arg(long, value_name = "MM")]
    height_mm: Option<f64>,
    /// Seed of the packing and of the bonded-contact choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print one JSON object on stdout instead of writing files.
    #[arg(long)]
    json: bool,
    /// Output folder for CSV, PNG, SVG and JSON.
    #[arg(long, value_name = "DIR", default_value = "lab-out")]
    out: PathBuf,
    /// Axial strain rate (1/s) in density-scaled time (Δt = 1e-7 s): strain per step =
    /// rate × 1e-7. The default keeps the loading quasi-static (mean unbalanced force < 1 %
    /// of the mean contact force up to the peak, docs/physics.md §4.3; reported as
    /// unbalanced_ratio_mean). Table 2's unconfined peak scatters by several % with any
    /// change of the rate: its failure is chaotic, not a rate effect (README).
    #[arg(long, default_value_t = 1.25)]
    strain_rate: f64,
    /// Stop at this axial strain (%) if the post-peak drop has not come.
    #[arg(long, default_value_t = 3.0)]
    strain_cap_pct: f64,
    /// The starting material: a named one (`sanding material list`, e.g. table2), else a
    /// scenario file whose [material] table it is.
    #[arg(long, value_name = "NAME|FILE")]
    material: Option<PathBuf>,
    /// Contact modulus E_c (GPa); Table 2: 7.
    #[arg(long)]
    contact_modulus_gpa: Option<f64>,
    /// Contact ks/kn; Table 2: 0.2.
    #[arg(long)]
    stiffness_ratio: Option<f64>,
    /// Particle friction coefficient; Table 2: 1.5.
    #[arg(long)]
    friction: Option<f64>,
    /// Bond modulus Ē_c (GPa); Table 2: 20.
    #[arg(long)]
    bond_modulus_gpa: Option<f64>,
    /// Bond k̄s/k̄n; Table 2: 0.2.
    #[arg(long)]
    bond_stiffness_ratio: Option<f64>,
    /// Bond tensile strength σ̄_c (MPa); Table 2: 400.
    #[arg(long)]
    bond_tensile_mpa: Option<f64>,
    /// Bond shear strength τ̄_c (MPa); Table 2: 900.
    #[arg(long)]
    bond_shear_mpa: Option<f64>,
    /// Multiply both bond strengths by this (after the explicit values).
    #[arg(long, default_value_t = 1.0)]
    bond_strength_scale: f64,
    /// Fraction of contacts bonded; Table 2: 0.3 (0 = unbonded).
    #[arg(long)]
    bond_fraction: Option<f64>,
    /// Bond radius multiplier λ̄: MIN,MAX for U(MIN, MAX), or one value for a fixed λ̄;
    /// Table 2 read as U(0, 1) (the code draws from [0.001, 1]).
    #[arg(long, value_name = "MIN[,MAX]")]
    bond_radius_multiplier: Option<String>,
    /// Target porosity of the packing's generation (docs/physics.md §4.1: 0.36); the generator
    /// reaches about [0.35, 0.44] and says so otherwise.
    #[arg(long)]
    porosity: Option<f64>,
    /// Isotropic seating stress (MPa) at which the packing settles and the bonds are made
    /// (docs/physics.md §4.1 steps 5–6: 1 MPa). Higher values compact the packing further.
    #[arg(long)]
    seat_stress_mpa: Option<f64>,
    /// Before bonding, grow the balls with fewer than three contacts (floaters) by 2 % a
    /// round under the seating stress until none is left, none can grow (none may pass the
    /// largest radius) or 50 rounds have run, as Potyondy
    /// & Cundall's material genesis does (docs/physics.md §4.1 step 5). Off by default.
    #[arg(long)]
    eliminate_floaters: bool,
}

#[derive(Debug, Args)]
struct Triaxial {
    /// Confining stress σ3 (MPa, compression positive).
    #[arg(long, value_name = "MPa")]
    confining: f64,
    #[command(flatten)]
    common: Common,
}

#[derive(Debug, Args)]
struct EnvelopeArgs {
    /// Confining stresses (MPa), comma separated; 0 is the UCS test.
    #[arg(long, value_name = "MPa,...", default_value = "0,5,10,20")]
    confining: String,
    #[command(flatten)]
    common: Common,
}

#[derive(Debug, Args)]
struct SpecimenArgs {
    /// Radius of the hole (mm) whose wall is reported; the paper's borehole is 8 mm. Its
    /// wall band must lie inside the specimen: with the default plug (radius 12.6 mm) up
    /// to about 10 mm.
    #[arg(long, value_name = "MM", default_value_t = 8.0)]
    hole_radius_mm: f64,
    #[command(flatten)]
    common: Common,
}

#[derive(Debug, Args)]
struct CalibrateArgs {
    /// Target Young's modulus E50 (GPa); Table 1 gives none.
    #[arg(long)]
    target_e_gpa: Option<f64>,
    /// Target Poisson's ratio (Table 1: 0.2).
    #[arg(long)]
    target_nu: Option<f64>,
    /// Target UCS (MPa; Table 1's c and φ imply 21.56, §3.2 says about 20).
    #[arg(long)]
    target_ucs_mpa: Option<f64>,
    /// Target cohesion (MPa; Table 1: 4.3); needs an envelope per evaluation.
    #[arg(long)]
    target_c_mpa: Option<f64>,
    /// Target friction angle (degrees; Table 1: 46.5); needs an envelope per evaluation.
    #[arg(long)]
    target_phi_deg: Option<f64>,
    /// Use Table 1's targets (ν 0.2, c 4.3 MPa, φ 46.5° and the UCS they imply, 21.56 MPa) for any not given.
    #[arg(long)]
    table1: bool,
    /// Compare ν averaged over the envelope's confinements with its target, as Table 1's ν
    /// was "averaged at different effective confining stresses" (default: the unconfined
    /// test's ν).
    #[arg(long)]
    nu_over_confinements: bool,
    /// Micro-properties to search, comma separated: contact_modulus (ec), bond_modulus
    /// (ebar), moduli (both), tensile_strength (sigma), shear_strength (tau), strengths
    /// (both), friction (mu), stiffness_ratio (ks: contacts and bonds), bond_fraction.
    #[arg(long, default_value = "strengths,tau,ks")]
    params: String,
    /// Confinements (MPa) of the envelope used for c and φ.
    #[arg(long, default_value = "0,5,10")]
    envelope_confining: String,
    /// Most test evaluations (an envelope counts as one).
    #[arg(long, default_value_t = 16)]
    max_evals: usize,
    /// Stop when every target is within this relative error.
    #[arg(long, default_value_t = 0.03)]
    tolerance: f64,
    #[command(flatten)]
    seeds: super::SeedArgs,
    /// Where to write the calibrated [material] fragment; default OUT/calibrated.toml.
    #[arg(long, value_name = "FILE")]
    write: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

/// The confinements of an envelope, `option` naming where they came from: at least
/// `at_least`, each in [0, 1000] MPa, strictly ascending (a Mohr–Coulomb fit needs distinct
/// points).
fn list_mpa(option: &str, s: &str, at_least: usize) -> anyhow::Result<Vec<f64>> {
    let v = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<Vec<f64>, _>>()
        .with_context(|| format!("{option}: expected comma-separated numbers (MPa), got {s:?}"))?;
    anyhow::ensure!(
        v.len() >= at_least,
        "{option}: at least {at_least} confinements are needed, got {s:?}"
    );
    anyhow::ensure!(
        v.iter().all(|x| (0.0..=1000.0).contains(x)),
        "{option}: each confinement must be in [0, 1000] MPa, got {s:?}"
    );
    anyhow::ensure!(
        v.windows(2).all(|w| w[0] < w[1]),
        "{option}: the confinements must be strictly ascending, got {s:?}"
    );
    Ok(v.into_iter().map(|x| x * 1e6).collect())
}

impl Common {
    /// The test these options describe, read by the library ([`LabOptions::test_params`]).
    fn params(&self) -> anyhow::Result<TestParams> {
        let bond_radius_multiplier = match &self.bond_radius_multiplier {
            None => None,
            Some(l) => {
                let v = l
                    .split(',')
                    .map(|t| t.trim().parse::<f64>())
                    .collect::<Result<Vec<_>, _>>()
                    .ok()
                    .filter(|v| v.len() == 1 || v.len() == 2)
                    .with_context(|| {
                        format!(
                            "--bond-radius-multiplier: expected MIN,MAX or one number, got {l:?}"
                        )
                    })?;
                Some((v[0], *v.last().unwrap_or(&v[0])))
            }
        };
        let o = LabOptions {
            small: self.small,
            radius_mm: self.radius_mm,
            height_mm: self.height_mm,
            seed: self.seed,
            strain_rate: self.strain_rate,
            strain_cap_pct: self.strain_cap_pct,
            material: self.material.clone(),
            contact_modulus_gpa: self.contact_modulus_gpa,
            stiffness_ratio: self.stiffness_ratio,
            friction: self.friction,
            bond_modulus_gpa: self.bond_modulus_gpa,
            bond_stiffness_ratio: self.bond_stiffness_ratio,
            bond_tensile_mpa: self.bond_tensile_mpa,
            bond_shear_mpa: self.bond_shear_mpa,
            bond_strength_scale: self.bond_strength_scale,
            bond_fraction: self.bond_fraction,
            bond_radius_multiplier,
            porosity: self.porosity,
            seat_stress_mpa: self.seat_stress_mpa,
            eliminate_floaters: self.eliminate_floaters,
        };
        let p = o.test_params(|f| format!("--{}", f.replace('_', "-")))?;
        if !self.json {
            // The results go there after the tests: a folder that cannot take them is
            // refused now, not after hours of loading.
            mkdir(&self.out)?;
            let probe = self
                .out
                .join(format!(".sanding-probe-{}", std::process::id()));
            std::fs::write(&probe, b"")
                .with_context(|| format!("--out {}: cannot write there", self.out.display()))?;
            let _ = std::fs::remove_file(&probe);
        }
        Ok(p)
    }
}

fn mkdir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("--out: creating {}", dir.display()))
}

/// [`sanding::fsutil::write_atomic`], its error naming the file.
fn write_file(path: &Path, data: &[u8]) -> anyhow::Result<()> {
    sanding::fsutil::write_atomic(path, data).with_context(|| format!("writing {}", path.display()))
}

/// Runs a lab command on a worker of its own thread pool (all cores, or `RAYON_NUM_THREADS`):
/// from the main thread, every parallel loop of every step would be handed to the pool and
/// waited for, which cost a fifth of a small specimen's CPU time in system calls.
pub fn run(args: LabArgs) -> anyhow::Result<()> {
    super::run::pool(None)?.install(|| run_in_pool(args))
}

fn run_in_pool(args: LabArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    match args.test {
        LabCommand::Ucs(c) => single(&c, 0.0, t0),
        LabCommand::Triaxial(t) => {
            if !(0.0..=1000.0).contains(&t.confining) {
                bail!("--confining must be in [0, 1000] MPa, got {}", t.confining);
            }
            single(&t.common, t.confining * 1e6, t0)
        }
        LabCommand::Specimen(a) => specimen(&a),
        LabCommand::Envelope(e) => {
            let p = e.common.params()?;
            let conf = list_mpa("--confining", &e.confining, 2)?;
            let env = envelope(&p, &conf)?;
            if e.common.json {
                println!("{}", serde_json::to_string(&env)?);
                return Ok(());
            }
            let out = &e.common.out;
            mkdir(out)?;
            for t in &env.tests {
                let stem = format!("triaxial-{}mpa", t.confining_mpa);
                t.write(
                    out,
                    &stem,
                    &format!("Compression test, σ3 = {} MPa", t.confining_mpa),
                )?;
            }
            let mut csv = String::from("confining_mpa,sigma3_at_peak_mpa,peak_sigma1_mpa,youngs_modulus_gpa,poisson_ratio,broken_tension,broken_shear\n");
            for t in &env.tests {
                csv.push_str(&format!(
                    "{},{:.4},{:.4},{:.4},{:.4},{},{}\n",
                    t.confining_mpa,
                    t.lateral_stress_at_peak_mpa,
                    t.peak_stress_mpa,
                    t.youngs_modulus_gpa,
                    t.poisson_ratio,
                    t.bonds_broken_tension,
                    t.bonds_broken_shear
                ));
            }
            write_file(&out.join("envelope.csv"), csv.as_bytes())?;
            write_file(
                &out.join("envelope.json"),
                (serde_json::to_string_pretty(&env)? + "\n").as_bytes(),
            )?;
            MohrFigure {
                envelope: &env,
                title: "Mohr circles and Mohr–Coulomb envelope".into(),
                reference: Some((4.3, 46.5, "paper Table 1: c = 4.3 MPa, φ = 46.5°".into())),
            }
            .save(&out.join("envelope"))?;
            for t in &env.tests {
                println!(
                    "σ3 {:>5.1} MPa: σ1 peak {:.2} MPa, E50 {:.2} GPa, ν {:.3}, broken {} tension / {} shear",
                    t.lateral_stress_at_peak_mpa,
                    t.peak_stress_mpa,
                    t.youngs_modulus_gpa,
                    t.poisson_ratio,
                    t.bonds_broken_tension,
                    t.bonds_broken_shear
                );
            }
            match &env.fit {
                Some(f) => println!(
                    "Mohr–Coulomb fit: C0 {:.2} MPa, N {:.3}, c {:.2} MPa, φ {:.1}° (R² {:.4})",
                    f.c0_mpa, f.n, f.cohesion_mpa, f.friction_angle_deg, f.r2
                ),
                None => println!("no Mohr–Coulomb fit (fewer than two confinements or N <= 1)"),
            }
            println!(
                "wrote {}/envelope.{{csv,json,png,svg}} and one curve per test in {:.1} s",
                out.display(),
                t0.elapsed().as_secs_f64()
            );
            Ok(())
        }
        LabCommand::Calibrate(a) => {
            let base = a.common.params()?;
            let targets = Targets {
                nu_over_confinements: a.nu_over_confinements,
                ..Targets::from_user_units(
                    a.table1,
                    a.target_e_gpa,
                    a.target_nu,
                    a.target_ucs_mpa,
                    a.target_c_mpa,
                    a.target_phi_deg,
                )
            };
            let params = a
                .params
                .split(',')
                .map(|s| {
                    CalParam::parse(s.trim())
                        .with_context(|| format!("unknown --params entry {s:?}"))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            let cp = CalibrateParams {
                base,
                targets,
                params,
                confinements: list_mpa("--envelope-confining", &a.envelope_confining, 1)?,
                max_evals: a.max_evals,
                tolerance: a.tolerance,
                seeds: a.seeds.get()?.unwrap_or_default(),
            };
            let cal = calibrate(&cp)?;
            let secs = t0.elapsed().as_secs_f64();
            let toml = format!(
                "# Calibrated by `sanding lab calibrate` ({} evaluations, {:.0} s, seed {}).\n# Residuals: {}\n{}",
                cal.evaluations.len(),
                secs,
                if cp.seeds.is_empty() {
                    a.common.seed.to_string()
                } else {
                    format!(
                        "means over seeds {}",
                        cp.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
                    )
                },
                cal.residuals
                    .iter()
                    .map(|r| format!("{} {:+.2} %", r.name, 100.0 * r.relative))
                    .collect::<Vec<_>>()
                    .join(", "),
                cal.material.to_toml()
            );
            let path = a
                .write
                .clone()
                .unwrap_or_else(|| a.common.out.join("calibrated.toml"));
            if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                mkdir(d)?;
            }
            write_file(&path, toml.as_bytes())?;
            if a.common.json {
                println!("{}", serde_json::to_string(&cal)?);
                return Ok(());
            }
            mkdir(&a.common.out)?;
            write_file(
                &a.common.out.join("calibration.json"),
                (serde_json::to_string_pretty(&cal)? + "\n").as_bytes(),
            )?;
            println!(
                "{} after {} evaluations in {:.1} s (objective {:.3e})",
                if cal.converged {
                    "converged"
                } else {
                    "stopped (not converged)"
                },
                cal.evaluations.len(),
                secs,
                cal.objective
            );
            for r in &cal.residuals {
                println!(
                    "  {:<16} target {:>9.4}  achieved {:>9.4}  residual {:+.2} %",
                    r.name,
                    r.target,
                    r.achieved,
                    100.0 * r.relative
                );
            }
            print!("{}", cal.material.to_toml());
            println!("wrote {}", path.display());
            Ok(())
        }
    }
}

fn specimen(a: &SpecimenArgs) -> anyhow::Result<()> {
    let c = &a.common;
    let p = c.params()?;
    let prep = prepare(&p.specimen)?;
    let r = specimen_report(&prep, &p, a.hole_radius_mm * 1e-3)?;
    let json = serde_json::to_string(&r)?;
    if c.json {
        println!("{json}");
        return Ok(());
    }
    mkdir(&c.out)?;
    let path = c.out.join("specimen.json");
    write_file(&path, (json + "\n").as_bytes())?;
    println!(
        "{} balls, {:.1} × {:.1} mm, porosity {:.4}, coordination {:.2}, {} bonds, {:.1} % of \
         the balls without a bond, {:.1} % with fewer than three contacts; at the wall of a \
         {} mm hole ({} balls taken out), {:.1} % of the {} balls within {:.2} mm",
        r.balls,
        2.0 * r.specimen_radius_mm,
        r.specimen_height_mm,
        r.porosity,
        r.coordination,
        r.bonds_installed,
        100.0 * r.unbonded_share,
        100.0 * r.floater_share,
        r.hole_radius_mm,
        r.hole_removed,
        100.0 * r.hole_wall_unbonded_share,
        r.hole_wall_balls,
        r.hole_wall_band_mm
    );
    println!("wrote {}", path.display());
    Ok(())
}

fn single(c: &Common, confining: f64, t0: Instant) -> anyhow::Result<()> {
    let p = TestParams {
        confining,
        ..c.params()?
    };
    let r = compression_test(&p)?;
    if c.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    mkdir(&c.out)?;
    let (stem, title) = if confining > 0.0 {
        (
            format!("triaxial-{}mpa", confining / 1e6),
            format!("Triaxial compression, σ3 = {} MPa", confining / 1e6),
        )
    } else {
        ("ucs".to_string(), "Unconfined compression".to_string())
    };
    r.write(&c.out, &stem, &title)?;
    println!(
        "peak σ1 {:.2} MPa at εa {:.3} %, E50 {:.2} GPa, ν {:.3}, bonds {} installed, broken {} \
         tension / {} shear; {} balls, {:.1} × {:.1} mm, unbalanced ratio to peak {:.2} % \
         (max {:.2} %), stopped by {}, {:.1} s",
        r.peak_stress_mpa,
        100.0 * r.axial_strain_at_peak,
        r.youngs_modulus_gpa,
        r.poisson_ratio,
        r.bonds_installed,
        r.bonds_broken_tension,
        r.bonds_broken_shear,
        r.balls,
        2.0 * r.specimen_radius_mm,
        r.specimen_height_mm,
        100.0 * r.unbalanced_ratio_mean,
        100.0 * r.unbalanced_ratio_max,
        r.stopped_by,
        t0.elapsed().as_secs_f64()
    );
    println!("wrote {}/{stem}.{{csv,json,png,svg}}", c.out.display());
    Ok(())
}
