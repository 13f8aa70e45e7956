//! Saving and restoring the exact state (serde + postcard): a resumed run continues
//! bit-identically to one that never stopped. The file starts with a magic string and a
//! format version so that a file of another version is refused with a clear message.

use std::path::Path;

use crate::fsutil::write_atomic;

use super::sim::Simulation;
use super::step::Outputs;
use super::DemError;

const MAGIC: &[u8; 8] = b"SANDDEM\0";
/// Version of the state file format; bump it whenever a saved struct changes.
pub const FORMAT_VERSION: u32 = 1;

impl Simulation {
    /// The state as bytes: magic, format version (little endian), postcard body.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(64 + 200 * self.particles.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        let body = postcard::to_allocvec(self).expect("serialising the state cannot fail");
        out.extend_from_slice(&(body.len() as u64).to_le_bytes());
        out.extend_from_slice(&body);
        out
    }

    /// Restores a state written by [`Simulation::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DemError> {
        if bytes.len() < 20 || &bytes[..8] != MAGIC {
            return Err(DemError::Format(
                "not a sanding state file (bad magic bytes)".into(),
            ));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
        if version != FORMAT_VERSION {
            return Err(DemError::Format(format!(
                "format version {version}, but this build reads version {FORMAT_VERSION}"
            )));
        }
        let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) as usize;
        let body = &bytes[20..];
        if body.len() != len {
            return Err(DemError::Format(format!(
                "truncated or padded: body has {} bytes, header says {len}",
                body.len()
            )));
        }
        let mut sim: Simulation = postcard::from_bytes(body)
            .map_err(|e| DemError::Format(format!("corrupt body: {e}")))?;
        sim.params.validate()?;
        // Derived buffers: rebuilt from the saved lists, without touching them.
        sim.rebuild_pair_incidence(Outputs::Zero);
        sim.rebuild_bond_incidence(Outputs::Zero);
        Ok(sim)
    }

    /// Writes the state to `path` atomically (a temporary file, then a rename).
    pub fn save(&self, path: &Path) -> Result<(), DemError> {
        write_atomic(path, &self.to_bytes()).map_err(DemError::Io)
    }

    /// Reads a state saved by [`Simulation::save`].
    pub fn load(path: &Path) -> Result<Self, DemError> {
        let bytes = std::fs::read(path)
            .map_err(|e| DemError::Format(format!("cannot read {}: {e}", path.display())))?;
        Self::from_bytes(&bytes)
    }
}
