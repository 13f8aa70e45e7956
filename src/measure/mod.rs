//! Measurement spheres (spec §5): count, porosity, stress, strain rate, coordination.
