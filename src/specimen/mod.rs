//! Synthetic sandstone specimens (spec §4): packing generation, compaction, bonding,
//! drilling. This first part holds the packing generators.

pub mod packing;
