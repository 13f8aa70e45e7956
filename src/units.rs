//! Unit conversions. Inside the code everything is SI (m, kg, s, N, Pa); inputs and
//! reports use the units people use (mm, MPa, GPa, Darcy, cP, cm³/s). Conventions: docs/physics.md §0.

/// One Darcy in m².
pub const DARCY: f64 = 9.869233e-13;
/// One centipoise in Pa·s.
pub const CENTIPOISE: f64 = 1e-3;
/// One MPa in Pa.
pub const MPA: f64 = 1e6;
/// One GPa in Pa.
pub const GPA: f64 = 1e9;
/// One millimetre in m.
pub const MM: f64 = 1e-3;
/// One cm³/s in m³/s.
pub const CM3_PER_S: f64 = 1e-6;
