//! # sanding
//!
//! A 3D bonded-particle Discrete Element Method (DEM) coupled two ways to a Darcy
//! fluid-flow model, for simulating sand production around boreholes.
//!
//! The physics follows the paper *"A new approach to DEM simulation of sand production"*;
//! `docs/physics.md` states every law the code implements, with the paper's equation
//! numbers and the choices made where the paper is silent (cited as "docs/physics.md §N").
//! `docs/architecture.md` says where each law lives and how to extend the code.
//!
//! ## Module map
//!
//! | module | holds |
//! |---|---|
//! | [`dem`] | the engine: balls, cell list, contacts, parallel bonds, walls and servo, damping, time step, the one `step()` |
//! | [`domain`] | the engine split over ranks by space: regions, ghosts, migration, the `Comm` seam (one process, threads, MPI) |
//! | [`specimen`] | synthetic rock: radius-expansion generation, compaction, bonding, drilling |
//! | [`measure`] | measurement spheres: porosity, stress, strain rate, coordination |
//! | [`flow`] | the cylindrical grid, the Darcy solve, shape functions, seepage force, permeability update |
//! | [`coupling`] | DEM steps per flow iteration, production of sand, steady state |
//! | [`analytical`] | Risnes et al. (1982) and Kirsch reference solutions |
//! | [`lab`] | the virtual laboratory: UCS, triaxial, envelope, calibration |
//! | [`scenario`] | the TOML scenario schema, presets, validation, the run driver, the specimen cache |
//! | [`output`] | CSV tables, VTK for ParaView, figures, breakout metrics |
//! | [`run_folder`] | the files of a run folder as types, and `RunFolder`, their one reader |
//! | [`reproduce`] | the paper's cases and the report |
//! | [`batch`] | batches of runs: a base scenario, overrides and seeds, restartable, `batch.csv` |
//! | [`cancel`] | the stop token a run checks at its checkpointable points |
//! | [`bench`](mod@bench) | the stepping benchmark of `sanding bench`: timing, packing files, the LIGGGHTS comparison |
//! | [`exact`] | exact, order-independent sums of `f64` (global sums over balls) |
//! | [`fsutil`], [`units`], [`clock`] | atomic writes; unit conversions; the process's CPU clock |
//!
//! Data flows one way: [`scenario`] → [`specimen`] → [`dem`] ⇄ [`coupling`] ⇄ [`flow`] →
//! [`output`]. [`dem`] knows nothing above it; [`analytical`] stands alone; the command
//! line (`src/cli/`) parses, calls the library and prints.

/// The commit this library was built from (short hash, `-modified` when its sources
/// differ from it, `unknown` outside a git checkout; `build.rs`): recorded with every result.
pub const BUILD: &str = env!("SANDING_BUILD");

pub mod analytical;
pub mod batch;
pub mod bench;
pub mod cancel;
pub mod clock;
pub mod coupling;
pub mod dem;
pub mod domain;
pub mod exact;
pub mod flow;
pub mod fsutil;
pub mod lab;
pub mod measure;
pub mod output;
pub mod reproduce;
pub mod run_folder;
pub mod scenario;
pub mod specimen;
pub mod units;
