//! A run's checkpoint: everything needed to continue it exactly, and the file framing that
//! makes damage visible. The file is a magic tag, the format version, the payload's length
//! and its CRC-32, then the payload. A checkpoint that was truncated, emptied or had a byte
//! flipped is refused as damaged before any of it is decoded, so a damaged file can neither
//! crash a resume nor silently change its results. The last two checkpoints are kept
//! ([`FILE`], [`PREVIOUS`]), so a damaged newest one is not the end of a run.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::record::RunRecords;
use super::run::RunError;
use crate::coupling::CouplingState;
use crate::fsutil::write_atomic_with;

/// The first bytes of every run checkpoint.
pub const MAGIC: &[u8; 8] = b"SANDRUN\0";
/// Version of the run checkpoint format (3: length and CRC-32 of the payload; 4: the
/// coupling's block-porosity rule; 5: the sanding-onset rule and the grains produced per
/// block sphere; 6: runs on MPI ranks; 7: the flow phase's CPU seconds).
pub const VERSION: u32 = 7;
/// magic, version, payload length (u64), CRC-32 of the payload (u32).
const HEADER: usize = 8 + 4 + 8 + 4;

/// The name of the newest checkpoint in a run folder.
pub const FILE: &str = "checkpoint.bin";
/// The one before it, kept so that a damaged newest one is not the end of the run.
pub const PREVIOUS: &str = "checkpoint.prev.bin";

/// Why a checkpoint file cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Damage {
    #[error("it is not a sanding checkpoint")]
    NotACheckpoint,
    #[error("checkpoint version {found}, this build reads {VERSION}")]
    Version { found: u32 },
    #[error("checkpoint damaged: {0}")]
    Damaged(&'static str),
}

/// The framed bytes of `payload`.
pub fn seal(payload: &[u8]) -> Vec<u8> {
    let mut b = Vec::with_capacity(HEADER + payload.len());
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&VERSION.to_le_bytes());
    b.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    b.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    b.extend_from_slice(payload);
    b
}

/// The payload of framed bytes, once its length and checksum hold.
pub fn open(b: &[u8]) -> Result<&[u8], Damage> {
    if b.is_empty() {
        return Err(Damage::Damaged("the file is empty"));
    }
    if b.len() < 12 || &b[..8] != MAGIC {
        return Err(if b.len() < 8 && MAGIC.starts_with(b) {
            Damage::Damaged("the file is truncated")
        } else {
            Damage::NotACheckpoint
        });
    }
    let found = u32::from_le_bytes(b[8..12].try_into().expect("4 bytes"));
    if found != VERSION {
        return Err(Damage::Version { found });
    }
    if b.len() < HEADER {
        return Err(Damage::Damaged("the file is truncated"));
    }
    let len = u64::from_le_bytes(b[12..20].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(b[20..24].try_into().expect("4 bytes"));
    let payload = &b[HEADER..];
    if payload.len() as u64 != len {
        return Err(Damage::Damaged(if (payload.len() as u64) < len {
            "the file is truncated"
        } else {
            "the file is longer than it says"
        }));
    }
    if crc32fast::hash(payload) != crc {
        return Err(Damage::Damaged("its checksum does not match"));
    }
    Ok(payload)
}

/// The paths of the newest and the previous checkpoint of a run folder.
pub fn paths(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join(FILE), dir.join(PREVIOUS))
}

/// Everything needed to continue a run exactly.
#[derive(Serialize, Deserialize)]
pub struct Checkpoint {
    /// [`crate::specimen::Specimen::to_bytes`].
    pub specimen: Vec<u8>,
    /// The coupled stage's state; `None` for a dry run.
    pub coupling: Option<CouplingState>,
    /// The run's tables so far, so that a resumed run writes the same files.
    pub records: RunRecords,
}

/// Which of the two kept checkpoints to resume from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Which {
    /// The newest ([`FILE`]).
    #[default]
    Newest,
    /// The one before it ([`PREVIOUS`]), for when the newest is damaged.
    Previous,
}

/// Writes `c` as the newest checkpoint of `dir`, keeping the one it replaces as
/// [`PREVIOUS`]. The new one is written and synced under a temporary name first; only then
/// is the newest renamed to [`PREVIOUS`] and the new one to [`FILE`]. So at every moment at
/// least one whole checkpoint is on disk, and [`FILE`] is missing only between two renames
/// (a full disk leaves both old ones as they were).
pub fn save(dir: &Path, c: &Checkpoint) -> Result<(), RunError> {
    let (newest, previous) = paths(dir);
    let bytes = seal(&postcard::to_allocvec(c).expect("a checkpoint serialises"));
    let keep_newest = || {
        if newest.exists() {
            std::fs::rename(&newest, &previous)?;
        }
        Ok(())
    };
    write_atomic_with(&newest, &bytes, keep_newest).map_err(|source| RunError::Io {
        path: newest.display().to_string(),
        source,
    })
}

/// Reads the checkpoint `which` of `dir`. A damaged one is refused with "checkpoint damaged:
/// FILE" and, when the other one is whole, how to resume from it.
pub fn load(dir: &Path, which: Which) -> Result<Checkpoint, RunError> {
    let (newest, previous) = paths(dir);
    let (path, other) = match which {
        Which::Newest => (&newest, &previous),
        Which::Previous => (&previous, &newest),
    };
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(RunError::Refused(missing(dir, which, other)));
        }
        Err(source) => {
            return Err(RunError::Io {
                path: path.display().to_string(),
                source,
            })
        }
    };
    let decoded = open(&bytes).and_then(|payload| {
        postcard::from_bytes::<Checkpoint>(payload)
            .map_err(|_| Damage::Damaged("its contents do not decode"))
    });
    decoded.map_err(|d| {
        let hint = if which == Which::Newest && whole(previous.as_path()) {
            format!(
                "; the previous checkpoint is whole: continue from it with `sanding resume \
                 --previous {}`",
                dir.display()
            )
        } else {
            String::new()
        };
        match d {
            Damage::Damaged(why) => RunError::Refused(format!(
                "checkpoint damaged: {} ({why}){hint}",
                path.display()
            )),
            other => RunError::Refused(format!("{}: {other}{hint}", path.display())),
        }
    })
}

/// Whether `path` holds a checkpoint whose framing and checksum hold.
fn whole(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| open(&b).is_ok())
}

/// The message for a missing checkpoint: what the folder holds instead, and what to do.
fn missing(dir: &Path, which: Which, other: &Path) -> String {
    let d = dir.display();
    if which == Which::Previous {
        return if other.exists() {
            format!("{d}: no previous checkpoint is kept; resume from the newest with `sanding resume {d}`")
        } else {
            format!("{d}: no checkpoint to resume from")
        };
    }
    if other.exists() {
        // A stop between the two renames of `save`.
        return format!(
            "{d}: the newest checkpoint is missing but the previous one is kept: continue from \
             it with `sanding resume --previous {d}`"
        );
    }
    if dir.join("summary.json").exists() {
        return format!("{d}: the run is finished; there is nothing to resume");
    }
    format!(
        "{d}: no checkpoint to resume from: the run stopped before its first checkpoint (during \
         specimen preparation or the first flow iteration). Start it again with `sanding run \
         --force --out {d} ...`, or delete the folder"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_damage_is_refused() {
        let payload: Vec<u8> = (0..1000u32).map(|i| (i * 7 % 251) as u8).collect();
        let good = seal(&payload);
        assert_eq!(open(&good).unwrap(), &payload[..]);
        assert_eq!(open(&[]), Err(Damage::Damaged("the file is empty")));
        for cut in [1, 7, 12, 20, HEADER, good.len() - 1] {
            assert!(
                matches!(open(&good[..cut]), Err(Damage::Damaged(_))),
                "cut at {cut}"
            );
        }
        // Every single flipped bit of the payload, length or checksum is caught.
        for i in 12..good.len() {
            for bit in 0..8 {
                let mut b = good.clone();
                b[i] ^= 1 << bit;
                assert!(
                    matches!(open(&b), Err(Damage::Damaged(_))),
                    "byte {i} bit {bit}"
                );
            }
        }
        let mut b = good.clone();
        b[8] = 2;
        assert_eq!(open(&b), Err(Damage::Version { found: 2 }));
        assert_eq!(
            open(b"not a checkpoint at all"),
            Err(Damage::NotACheckpoint)
        );
    }
}
