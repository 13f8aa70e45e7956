//! The discrete element engine (spec §1–§4.2).
