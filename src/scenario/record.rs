//! What a run writes as it goes: the tables of its folder (`series.csv`, `blocks.csv`,
//! `rings.csv`, `breakout.csv`, `breaks.csv`, `produced.csv`), the VTK frames, and the
//! breakout metrics of each iteration. The row types and their text are in
//! [`crate::output::table`]; this module gathers the rows from the specimen and the coupling.

use std::path::Path;

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use super::run::RunError;
use super::{Scenario, ShapeKind};
use crate::coupling::{Coupled, IterationRecord};
use crate::dem::BreakMode;
use crate::fsutil::write_atomic;
use crate::measure::{ParticleView, RingLayout};
use crate::output::breakout::{
    compute, BreakoutMetrics, BreakoutRow, HoleFrame, MetricsInput, OnsetCriterion,
};
use crate::output::table::{
    table_text, BlockRow, BreakRow, ProducedRow, RingRow, SeriesLayout, TableRow,
};
use crate::output::vtk::VtkSeries;
use crate::output::{BallsFrame, BondsFrame, BreakPoint, GridFrame, RingProfile, SeriesRow};
use crate::specimen::Specimen;

/// The tables a run builds up iteration by iteration, kept in the checkpoint so that a
/// resumed run writes the same files.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct RunRecords {
    pub blocks: Vec<BlockRow>,
    pub rings: Vec<RingRow>,
    pub breakout: Vec<BreakoutRow>,
    /// VTK frames written so far.
    pub vtk_frames: u64,
    /// Wall-clock seconds of the run so far, over every resume.
    pub wall_time: f64,
    /// Whether the pre-flow stage is done (a dry run's only stage).
    pub preparation_done: bool,
    /// Wall-clock seconds and DEM steps of the coupled iterations (the flow phase).
    pub flow_wall_time: f64,
    pub flow_steps: u64,
    /// CPU seconds of the process (all its threads) over the coupled iterations.
    pub flow_cpu_time: f64,
}

/// The wall stresses `series.csv` carries for this scenario's specimen.
pub fn series_layout(scn: &Scenario) -> SeriesLayout {
    match scn.specimen.shape {
        ShapeKind::Cylinder => SeriesLayout::Cylinder,
        ShapeKind::Box => SeriesLayout::Box,
    }
}

/// The `series.csv` row of one coupled iteration.
pub fn series_row(r: &IterationRecord, layout: SeriesLayout) -> SeriesRow {
    let [a, b, c] = r.sigma_mpa;
    let (x, y, rad, z) = match layout {
        SeriesLayout::Box => (Some(a), Some(b), None, Some(c)),
        SeriesLayout::Cylinder => (None, None, Some(a), Some(b)),
    };
    SeriesRow {
        time_s: r.time_s,
        step: r.step,
        load_step: r.load_step as u32,
        produced_mass_g: r.produced_mass_g,
        produced_count: r.produced_count,
        sanding_rate_g_s: r.sanding_rate_g_s,
        flow_rate_cm3_s: r.flow_rate_cm3_s,
        bonds_broken_tension: r.bonds_broken_tension,
        bonds_broken_shear: r.bonds_broken_shear,
        sigma_x_mpa: x,
        sigma_y_mpa: y,
        sigma_r_mpa: rad,
        sigma_z_mpa: z,
        p0_mpa: r.p0_mpa,
        mean_porosity: r.mean_porosity,
        mean_permeability_darcy: r.mean_permeability_darcy,
        dt_s: r.dt_s,
        damping: r.damping,
    }
}

fn series(scn: &Scenario, c: Option<&Coupled>) -> Vec<SeriesRow> {
    let layout = series_layout(scn);
    c.map(|c| {
        c.state
            .records
            .iter()
            .map(|r| series_row(r, layout))
            .collect()
    })
    .unwrap_or_default()
}

fn write_table<R: TableRow>(
    dir: &Path,
    name: &str,
    rows: &[R],
    layout: SeriesLayout,
) -> Result<(), RunError> {
    let p = dir.join(name);
    write_atomic(&p, table_text(rows, layout).as_bytes()).map_err(|source| RunError::Io {
        path: p.display().to_string(),
        source,
    })
}

/// Writes series.csv, blocks.csv, rings.csv, breakout.csv, breaks.csv and produced.csv.
pub fn write_tables(
    scn: &Scenario,
    dir: &Path,
    spec: &Specimen,
    c: Option<&Coupled>,
    rec: &RunRecords,
) -> Result<(), RunError> {
    let layout = series_layout(scn);
    write_table(dir, "series.csv", &series(scn, c), layout)?;
    write_table(dir, "blocks.csv", &rec.blocks, layout)?;
    write_table(dir, "rings.csv", &rec.rings, layout)?;
    write_table(dir, "breakout.csv", &rec.breakout, layout)?;
    let breaks: Vec<BreakRow> = spec.sim.breaks.iter().map(BreakRow::from).collect();
    write_table(dir, "breaks.csv", &breaks, layout)?;
    let produced: Vec<ProducedRow> = c
        .map(|c| {
            c.state
                .produced
                .iter()
                .map(|g| ProducedRow {
                    time_s: g.time,
                    id: g.id,
                    radius_mm: g.radius * 1e3,
                    mass_g: g.mass * 1e3,
                    origin_x_mm: g.origin[0] * 1e3,
                    origin_y_mm: g.origin[1] * 1e3,
                    origin_z_mm: g.origin[2] * 1e3,
                    preflow: g.preflow,
                })
                .collect()
        })
        .unwrap_or_default();
    write_table(dir, "produced.csv", &produced, layout)
}

/// σr and σθ from rings of measurement spheres (radial spacing and sphere size from the
/// scenario's output section), with the pore pressure at the ring's spheres when the flow
/// runs; appends the rows to `rec.rings` and returns the profile.
pub fn measure_rings(
    spec: &Specimen,
    scn: &Scenario,
    c: Option<&Coupled>,
    rec: &mut RunRecords,
) -> Option<RingProfile> {
    let hole = spec.hole_radius?;
    let rm = scn.output.ring_sphere_radius_mm * 1e-3;
    let layout = RingLayout {
        axis: spec.axis,
        hole_radius: hole,
        outer_radius: spec.shape.max_flow_radius() - rm,
        z: 0.5 * spec.shape.height(),
        sphere_radius: rm,
        spacing: scn.output.ring_spacing_mm * 1e-3,
    };
    if layout.radii().is_empty() {
        return None;
    }
    let p = &spec.sim.particles;
    let view = ParticleView::of(p);
    // The last step's forces: kept beside the state when it was gathered from ranks.
    let (contacts, walls) = match c {
        Some(c) => c.force_samples(),
        None => (spec.sim.contact_samples(), spec.sim.wall_contact_samples()),
    };
    let rings = layout.measure(&view, &contacts, &walls);
    let t = spec.sim.time();
    let mut prof = RingProfile {
        time_s: t,
        ..Default::default()
    };
    for ring in rings {
        let pressure: f64 = c.map_or(0.0, |c| {
            ring.centres
                .iter()
                .map(|&x| c.field.pressure_at(&c.grid, x))
                .sum()
        });
        let (sr, st) = (ring.sigma_r / 1e6, ring.sigma_theta / 1e6);
        let pr = pressure / ring.centres.len() as f64 / 1e6;
        prof.r_mm.push(ring.radius * 1e3);
        prof.sigma_r_mpa.push(sr);
        prof.sigma_theta_mpa.push(st);
        rec.rings.push(RingRow {
            time_s: t,
            r_mm: ring.radius * 1e3,
            sigma_r_mpa: sr,
            sigma_theta_mpa: st,
            pressure_mpa: pr,
        });
    }
    Some(prof)
}

/// Appends this iteration's rows of `blocks.csv`.
pub fn push_blocks(c: &Coupled, rec: &mut RunRecords) {
    let g = &c.grid;
    let t = c.spec.sim.time();
    let counts = count_per_block(c);
    for (b, &count) in counts.iter().enumerate() {
        let [i, j, k] = g.block_ijk(b);
        let (r, th, z) = g.cylindrical(g.block_centre(b));
        let p = g
            .block_nodes(b)
            .iter()
            .map(|&n| c.field.nodal[n])
            .sum::<f64>()
            / 8.0;
        rec.blocks.push(BlockRow {
            time_s: t,
            i,
            j,
            k,
            r_mm: r * 1e3,
            theta_deg: th.to_degrees(),
            z_mm: z * 1e3,
            pressure_mpa: p / 1e6,
            permeability_darcy: g.permeability[b] / crate::units::DARCY,
            porosity: g.porosity[b],
            count,
        });
    }
}

fn count_per_block(c: &Coupled) -> Vec<u32> {
    let mut n = vec![0u32; c.grid.n_blocks()];
    for x in &c.spec.sim.particles.pos {
        if let Some(b) = c.grid.block_containing(*x) {
            n[b] += 1;
        }
    }
    n
}

/// Azimuth of σ'H from +x (degrees): the x walls carry `sigma_x_mpa`, the y walls
/// `sigma_y_mpa`, so σ'H is along x (0°) unless the y walls carry more (90°). Cylinders and
/// equal stresses have no preferred axis; 0° is used.
pub fn sigma_h_max_azimuth_deg(scn: &Scenario) -> f64 {
    match scn.specimen.shape {
        ShapeKind::Box if scn.loading.sigma_y_mpa > scn.loading.sigma_x_mpa => 90.0,
        _ => 0.0,
    }
}

/// The gap that ends a sector's failed zone ([`HoleFrame::depth_gap_mm`]): two mean ball
/// diameters, 2 (r_min + r_max). A connected failed zone has cracks at about every ball
/// contact, a ball diameter apart at most; two diameters allow one unbroken ball between.
pub fn depth_gap_mm(scn: &Scenario) -> f64 {
    2.0 * (scn.specimen.r_min_mm + scn.specimen.r_max_mm)
}

/// The hole as the metrics see it: axis `center` and radius (m) with the scenario's σ_H
/// direction and depth gap.
pub fn hole_frame(scn: &Scenario, center: DVec2, hole_radius: f64) -> HoleFrame {
    HoleFrame::new(center.to_array(), hole_radius, sigma_h_max_azimuth_deg(scn))
        .with_depth_gap_mm(depth_gap_mm(scn))
}

/// The hole axis (x, y) (m) of a scenario's specimen: the centre of a box, the origin of a
/// cylinder (as [`crate::specimen`] places them).
pub fn hole_axis(scn: &Scenario) -> DVec2 {
    match scn.specimen.shape {
        ShapeKind::Box => {
            DVec2::new(0.5 * scn.specimen.size_x_mm, 0.5 * scn.specimen.size_y_mm) * 1e-3
        }
        ShapeKind::Cylinder => DVec2::ZERO,
    }
}

/// The hole frame of a run folder's scenario, for metrics and figures re-made from files.
pub fn file_hole_frame(scn: &Scenario) -> HoleFrame {
    hole_frame(scn, hole_axis(scn), scn.loading.hole_radius_mm * 1e-3)
}

/// The breakout metrics of the specimen now: from the breaks since drilling, the balls, the
/// last ring profile and the series.
pub fn breakout_metrics(
    spec: &Specimen,
    scn: &Scenario,
    c: Option<&Coupled>,
    ring: Option<&RingProfile>,
) -> BreakoutMetrics {
    let t0 = spec.drill_time.unwrap_or(0.0);
    let breaks: Vec<BreakPoint> = spec
        .sim
        .breaks
        .iter()
        .filter(|b| b.time >= t0 && b.mode != BreakMode::Removal)
        .map(BreakPoint::from)
        .collect();
    let p = &spec.sim.particles;
    let balls: Vec<(DVec3, f64)> = p
        .id_order()
        .into_iter()
        .map(|i| (p.pos[i], p.radius[i]))
        .collect();
    compute(&MetricsInput {
        hole: hole_frame(scn, spec.axis, spec.hole_radius.unwrap_or(0.0)),
        breaks: &breaks,
        balls: &balls,
        ring,
        series: &series(scn, c),
        onset: OnsetCriterion::default(),
    })
}

/// Appends this iteration's row of `breakout.csv`.
pub fn push_breakout(
    c: &Coupled,
    scn: &Scenario,
    ring: Option<&RingProfile>,
    rec: &mut RunRecords,
) {
    let m = breakout_metrics(&c.spec, scn, Some(c), ring);
    rec.breakout.push(BreakoutRow::new(
        c.spec.sim.time(),
        c.state.load_step as u32,
        &m,
    ));
}

/// The balls in id order, and where each engine index lands in it: a frame does not
/// depend on the balls' memory order.
fn balls_frame(spec: &Specimen) -> (BallsFrame, Vec<u32>) {
    let p = &spec.sim.particles;
    let order = p.id_order();
    let mut slot = vec![0u32; p.len()];
    for (k, &i) in order.iter().enumerate() {
        slot[i] = k as u32;
    }
    let bonds = spec.sim.bond_counts();
    let frame = BallsFrame {
        id: order.iter().map(|&i| p.id[i]).collect(),
        pos: order.iter().map(|&i| p.pos[i]).collect(),
        radius: order.iter().map(|&i| p.radius[i]).collect(),
        vel: order.iter().map(|&i| p.vel[i]).collect(),
        bond_count: order.iter().map(|&i| bonds[i]).collect(),
        produced: vec![false; p.len()],
    };
    (frame, slot)
}

/// Writes one VTK frame of the balls, bonds, breaks and flow grid.
pub fn write_vtk(vtk: &mut VtkSeries, c: &Coupled, rec: &mut RunRecords) -> Result<(), RunError> {
    let f = rec.vtk_frames;
    let t = c.spec.sim.time();
    let (balls, slot) = balls_frame(&c.spec);
    vtk.write_balls(f, t, &balls)?;
    let mut pairs: Vec<[u32; 2]> = c
        .spec
        .sim
        .bonds()
        .iter()
        .filter(|b| b.is_intact())
        .map(|b| [slot[b.a as usize], slot[b.b as usize]])
        .collect();
    pairs.sort_unstable();
    let bonds = BondsFrame { pairs };
    vtk.write_bonds(f, t, &balls, &bonds)?;
    let breaks: Vec<BreakPoint> = c.spec.sim.breaks.iter().map(BreakPoint::from).collect();
    vtk.write_breaks(f, t, &breaks)?;
    let grid = GridFrame::from_grid(&c.grid, &c.field.nodal, &count_per_block(c))?;
    vtk.write_grid(f, t, &grid)?;
    rec.vtk_frames += 1;
    Ok(())
}

/// The specimen's preparation log as `specimen.log` text: stage, steps, seconds, detail.
pub fn specimen_log(spec: &Specimen) -> String {
    use std::fmt::Write as _;
    let mut text = String::new();
    for r in &spec.log {
        let _ = writeln!(
            text,
            "{}\t{}\t{:.2} s\t{}",
            r.stage, r.steps, r.seconds, r.detail
        );
    }
    text
}
