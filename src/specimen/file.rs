//! Saving and loading a prepared specimen with its full state (bonds and contact history
//! included). The file is versioned; another version or a truncated file is refused.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Shape, Specimen, StageRecord};
use crate::dem::{DemError, Simulation};
use crate::fsutil::write_atomic;

const MAGIC: &[u8; 8] = b"SANDSPEC";
/// Version of the specimen file format.
pub const SPECIMEN_FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Meta {
    shape: Shape,
    axis: [f64; 2],
    hole_radius: Option<f64>,
    initial_mass: f64,
    drilled_mass: f64,
    drill_time: Option<f64>,
    log: Vec<StageRecord>,
}

impl Specimen {
    /// The specimen as bytes: magic, version, metadata length and body, then the DEM state.
    pub fn to_bytes(&self) -> Vec<u8> {
        let meta = Meta {
            shape: self.shape,
            axis: self.axis.to_array(),
            hole_radius: self.hole_radius,
            initial_mass: self.initial_mass,
            drilled_mass: self.drilled_mass,
            drill_time: self.drill_time,
            log: self.log.clone(),
        };
        let m = postcard::to_allocvec(&meta).expect("serialising metadata cannot fail");
        let mut out = Vec::new();
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&SPECIMEN_FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(m.len() as u64).to_le_bytes());
        out.extend_from_slice(&m);
        out.extend_from_slice(&self.sim.to_bytes());
        out
    }

    pub fn from_bytes(b: &[u8]) -> Result<Self, DemError> {
        if b.len() < 20 || &b[..8] != MAGIC {
            return Err(DemError::Format(
                "not a sanding specimen file (bad magic bytes)".into(),
            ));
        }
        let v = u32::from_le_bytes(b[8..12].try_into().unwrap());
        if v != SPECIMEN_FORMAT_VERSION {
            return Err(DemError::Format(format!(
                "specimen format version {v}, but this build reads version {SPECIMEN_FORMAT_VERSION}"
            )));
        }
        let len = u64::from_le_bytes(b[12..20].try_into().unwrap()) as usize;
        if b.len() < 20 + len {
            return Err(DemError::Format(
                "truncated specimen file (metadata)".into(),
            ));
        }
        let meta: Meta = postcard::from_bytes(&b[20..20 + len])
            .map_err(|e| DemError::Format(format!("corrupt specimen metadata: {e}")))?;
        let sim = Simulation::from_bytes(&b[20 + len..]).map_err(|e| match e {
            DemError::Format(m) => DemError::Format(format!("specimen state: {m}")),
            e => e,
        })?;
        Ok(Specimen {
            sim,
            shape: meta.shape,
            axis: glam::DVec2::from_array(meta.axis),
            hole_radius: meta.hole_radius,
            initial_mass: meta.initial_mass,
            drilled_mass: meta.drilled_mass,
            drill_time: meta.drill_time,
            log: meta.log,
        })
    }

    /// Writes the specimen atomically.
    pub fn save(&self, path: &Path) -> Result<(), DemError> {
        write_atomic(path, &self.to_bytes()).map_err(DemError::Io)
    }

    pub fn load(path: &Path) -> Result<Self, DemError> {
        let b = std::fs::read(path)
            .map_err(|e| DemError::Format(format!("cannot read {}: {e}", path.display())))?;
        Self::from_bytes(&b)
    }
}
