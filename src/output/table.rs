//! CSV helpers: write rows atomically, read a run's CSV files back into the structs of
//! [`super`] (for `sanding plot DIR`). Reading matches columns by header name and ignores
//! the others, so the files may carry more columns than these structs.

use std::collections::BTreeMap;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::{write_file, BreakPoint, GridFrame, OutputError, RingProfile};
use crate::dem::bond::BreakMode;
use crate::units::MM;

fn csv_err(path: &Path, source: csv::Error) -> OutputError {
    OutputError::Csv {
        path: path.display().to_string(),
        source,
    }
}

/// Serialises `rows` (with a header from the field names) into CSV text.
pub fn to_csv<T: Serialize>(rows: &[T]) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    w.into_inner().map_err(|e| csv::Error::from(e.into_error()))
}

/// Writes `rows` to `path` atomically. With no rows, nothing but an empty file is written
/// (the csv crate learns the header from the first row).
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<(), OutputError> {
    let bytes = to_csv(rows).map_err(|e| csv_err(path, e))?;
    write_file(path, &bytes)
}

/// Reads every row of a CSV file with a header line. When `path` is missing but `path.gz`
/// exists (a run folder kept compressed, as the committed reproduction is), that is read.
pub fn read_csv<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, OutputError> {
    fn rows<T: DeserializeOwned, R: std::io::Read>(
        mut r: csv::Reader<R>,
        path: &Path,
    ) -> Result<Vec<T>, OutputError> {
        r.deserialize()
            .collect::<Result<Vec<T>, _>>()
            .map_err(|e| csv_err(path, e))
    }
    let gz = gz_path(path);
    if !path.exists() && gz.exists() {
        let f = std::fs::File::open(&gz).map_err(|e| csv_err(&gz, csv::Error::from(e)))?;
        return rows(
            csv::Reader::from_reader(flate2::read::GzDecoder::new(f)),
            &gz,
        );
    }
    rows(
        csv::Reader::from_path(path).map_err(|e| csv_err(path, e))?,
        path,
    )
}

/// `path` with `.gz` appended.
fn gz_path(path: &Path) -> std::path::PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".gz");
    s.into()
}

/// Whether a table exists at `path`, plain or compressed (`path.gz`), for [`read_csv`].
pub fn csv_exists(path: &Path) -> bool {
    path.exists() || gz_path(path).exists()
}

/// One row of `rings.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RingRow {
    pub time_s: f64,
    pub r_mm: f64,
    pub sigma_r_mpa: f64,
    pub sigma_theta_mpa: f64,
    #[serde(default)]
    pub pressure_mpa: f64,
}

/// Groups ring rows by time into profiles sorted by radius, in time order.
pub fn ring_profiles(rows: &[RingRow]) -> Vec<RingProfile> {
    let mut by_t: BTreeMap<u64, Vec<RingRow>> = BTreeMap::new();
    for r in rows {
        // Times are non-negative, so their bit patterns sort like the values.
        by_t.entry(r.time_s.max(0.0).to_bits())
            .or_default()
            .push(*r);
    }
    by_t.into_values()
        .map(|mut v| {
            v.sort_by(|a, b| a.r_mm.total_cmp(&b.r_mm));
            RingProfile {
                time_s: v[0].time_s,
                r_mm: v.iter().map(|r| r.r_mm).collect(),
                sigma_r_mpa: v.iter().map(|r| r.sigma_r_mpa).collect(),
                sigma_theta_mpa: v.iter().map(|r| r.sigma_theta_mpa).collect(),
            }
        })
        .collect()
}

/// One row of `produced.csv`: a grain counted as produced, where it came from (mm) and
/// whether it fell before the flow began.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProducedRow {
    pub time_s: f64,
    pub id: u64,
    pub radius_mm: f64,
    pub mass_g: f64,
    pub origin_x_mm: f64,
    pub origin_y_mm: f64,
    pub origin_z_mm: f64,
    #[serde(default)]
    pub preflow: bool,
}

/// One row of `blocks.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BlockRow {
    pub time_s: f64,
    pub i: usize,
    pub j: usize,
    pub k: usize,
    #[serde(default)]
    pub r_mm: f64,
    #[serde(default)]
    pub theta_deg: f64,
    #[serde(default)]
    pub z_mm: f64,
    pub pressure_mpa: f64,
    pub permeability_darcy: f64,
    pub porosity: f64,
    #[serde(default)]
    pub count: u32,
}

/// Fills the block values of `geometry` (e.g. [`GridFrame::geometry`] of the run's grid) from
/// the rows of one time. Rows outside the grid are an error; blocks without a row keep their
/// values.
pub fn grid_from_blocks(geometry: &GridFrame, rows: &[BlockRow]) -> Result<GridFrame, OutputError> {
    let mut g = geometry.clone();
    g.validate()?;
    for r in rows {
        if r.i >= g.nr() || r.j >= g.ntheta || r.k >= g.nz() {
            return Err(OutputError::Input(format!(
                "blocks.csv row ({}, {}, {}) outside the {}x{}x{} grid",
                r.i,
                r.j,
                r.k,
                g.nr(),
                g.ntheta,
                g.nz()
            )));
        }
        let b = g.block_index(r.i, r.j, r.k);
        g.pressure_mpa[b] = r.pressure_mpa;
        g.permeability_darcy[b] = r.permeability_darcy;
        g.porosity[b] = r.porosity;
        g.count[b] = r.count;
    }
    g.node_pressure_mpa = None;
    Ok(g)
}

/// A proposed row of `breaks.csv`: time, contact point in mm, mode name.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BreakRow {
    pub time_s: f64,
    pub x_mm: f64,
    pub y_mm: f64,
    pub z_mm: f64,
    /// "tension", "shear" or "removal".
    pub mode: BreakModeName,
}

/// [`BreakMode`] spelled as in [`BreakMode::as_str`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BreakModeName {
    Tension,
    Shear,
    Removal,
}

impl From<BreakMode> for BreakModeName {
    fn from(m: BreakMode) -> Self {
        match m {
            BreakMode::Tension => Self::Tension,
            BreakMode::Shear => Self::Shear,
            BreakMode::Removal => Self::Removal,
        }
    }
}

impl From<BreakModeName> for BreakMode {
    fn from(m: BreakModeName) -> Self {
        match m {
            BreakModeName::Tension => Self::Tension,
            BreakModeName::Shear => Self::Shear,
            BreakModeName::Removal => Self::Removal,
        }
    }
}

impl From<&BreakPoint> for BreakRow {
    fn from(b: &BreakPoint) -> Self {
        Self {
            time_s: b.time,
            x_mm: b.pos.x / MM,
            y_mm: b.pos.y / MM,
            z_mm: b.pos.z / MM,
            mode: b.mode.into(),
        }
    }
}

impl From<&BreakRow> for BreakPoint {
    fn from(r: &BreakRow) -> Self {
        Self {
            time: r.time_s,
            pos: glam::DVec3::new(r.x_mm, r.y_mm, r.z_mm) * MM,
            mode: r.mode.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::SeriesRow;

    #[test]
    fn csv_round_trip_and_extra_columns() {
        let dir = std::env::temp_dir().join(format!("sanding-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("series.csv");
        std::fs::write(
            &p,
            "time_s,step,load_step,produced_mass_g,produced_count,sanding_rate_g_s,dt_s\n\
             0.0,0,0,0.0,0,0.0,1e-7\n0.1,10,1,0.25,3,,1e-7\n",
        )
        .unwrap();
        let rows: Vec<SeriesRow> = read_csv(&p).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].load_step, 1);
        assert_eq!(rows[1].produced_count, 3);
        assert!(rows[1].sanding_rate_g_s.is_nan() || rows[1].sanding_rate_g_s == 0.0);

        let b = BreakPoint {
            time: 0.5,
            pos: glam::DVec3::new(1e-3, 2e-3, 3e-3),
            mode: BreakMode::Shear,
        };
        let bp = dir.join("breaks.csv");
        write_csv(&bp, &[BreakRow::from(&b)]).unwrap();
        let text = std::fs::read_to_string(&bp).unwrap();
        assert!(text.starts_with("time_s,x_mm,y_mm,z_mm,mode\n"), "{text}");
        assert!(text.contains(",shear"));
        let back: Vec<BreakRow> = read_csv(&bp).unwrap();
        let bb = BreakPoint::from(&back[0]);
        assert_eq!(bb.mode, BreakMode::Shear);
        assert!((bb.pos - b.pos).length() < 1e-15);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn rings_group_by_time() {
        let row = |t, r, s| RingRow {
            time_s: t,
            r_mm: r,
            sigma_r_mpa: 0.0,
            sigma_theta_mpa: s,
            pressure_mpa: 0.0,
        };
        let p = ring_profiles(&[row(0.2, 9.0, 1.0), row(0.1, 8.0, 2.0), row(0.2, 8.0, 3.0)]);
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].time_s, 0.1);
        assert_eq!(p[1].r_mm, vec![8.0, 9.0]);
        assert_eq!(p[1].sigma_theta_mpa, vec![3.0, 1.0]);
    }
}
