//! Analytical reference solutions (spec §7): Risnes et al. (1982) and Kirsch.
