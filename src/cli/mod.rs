//! Command-line front ends. They parse, call the library and print; no physics here.
pub mod analytical;
pub mod bench;
pub mod lab;
pub mod reproduce;
pub mod run;
