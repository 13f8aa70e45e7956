//! A cache of prepared specimens. Generation, seating, compaction, bonding and
//! drilling depend only on `[run].seed`, `[material]`, `[specimen]` and `[loading]`; every
//! block case of the paper at one stress state (the outer-pressure series, the three
//! sensitivity studies and `block-iso`) shares them, and they take ≈ 10 min at paper size.
//! The cache stores the drilled specimen with its full state (the specimen file of
//! [`Specimen::save`]), so a run that loads it is bit-identical to one that prepares it: the
//! same guarantee as `sanding resume`.
//!
//! An entry is `KEY.spec` with the text it was made from in `KEY.key` (the TOML of the four
//! sections, the crate version and the specimen format version); a load checks the text,
//! not only the hash. The key does not see code changes within one version: delete the
//! cache folder after changing the physics of preparation (PFC users keep a saved specimen
//! in the same way, `restore` after `save`).

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{LoadingSection, MaterialSection, Scenario, SpecimenSection};
use crate::fsutil::write_atomic;
use crate::specimen::{Specimen, SPECIMEN_FORMAT_VERSION};

#[derive(Serialize)]
struct KeyInputs<'a> {
    version: &'a str,
    specimen_format: u32,
    seed: u64,
    material: &'a MaterialSection,
    specimen: &'a SpecimenSection,
    loading: &'a LoadingSection,
}

/// The text that identifies the prepared specimen of `scn`.
pub fn key_text(scn: &Scenario) -> String {
    toml::to_string(&KeyInputs {
        version: env!("CARGO_PKG_VERSION"),
        specimen_format: SPECIMEN_FORMAT_VERSION,
        seed: scn.run.seed,
        material: &scn.material,
        specimen: &scn.specimen,
        loading: &scn.loading,
    })
    .expect("the preparation sections serialise")
}

/// FNV-1a, 64 bit: stable across platforms and builds (a file name, not a security hash).
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf29ce484222325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

/// The cache entry of `scn` in `dir`: (specimen file, key file).
pub fn entry(dir: &Path, scn: &Scenario) -> (PathBuf, PathBuf) {
    let k = format!("{:016x}", fnv1a(&key_text(scn)));
    (dir.join(format!("{k}.spec")), dir.join(format!("{k}.key")))
}

/// The cached specimen of `scn`, if `dir` holds one made from the same inputs.
pub fn lookup(dir: &Path, scn: &Scenario) -> Option<Specimen> {
    let (spec, key) = entry(dir, scn);
    if std::fs::read_to_string(key).ok()? != key_text(scn) {
        return None;
    }
    Specimen::load(&spec).ok()
}

/// Stores the prepared specimen of `scn` in `dir` (specimen first, key last, both atomic:
/// an interrupted store leaves no entry that `lookup` accepts).
pub fn store(dir: &Path, scn: &Scenario, spec: &Specimen) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let (sp, key) = entry(dir, scn);
    write_atomic(&sp, &spec.to_bytes())?;
    write_atomic(&key, key_text(scn).as_bytes())
}
