//! Darcy flow on a cylindrical grid and its coupling quantities (spec §6).
