//! # sanding
//!
//! A 3D bonded-particle Discrete Element Method (DEM) coupled two ways to a Darcy
//! fluid-flow model, for simulating sand production around boreholes.
//!
//! The physics follows the paper in `shared/paper/sand-production-dem.txt` as made
//! implementable by `shared/spec/physics.md` (cited below as "spec §N").
//!
//! Data flows one way: scenario → specimen → [`dem`] ⇄ coupling ⇄ [`flow`] → output.
//! [`dem`] knows nothing above it; [`analytical`] stands alone.

pub mod analytical;
pub mod bench;
pub mod coupling;
pub mod dem;
pub mod flow;
pub mod fsutil;
pub mod lab;
pub mod measure;
pub mod output;
pub mod reproduce;
pub mod scenario;
pub mod specimen;
pub mod units;
