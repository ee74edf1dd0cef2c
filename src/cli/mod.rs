//! Implementations of the `biplane` subcommands; `main.rs` parses arguments and calls these.
//! Each returns plain data (serialisable for `--json`) plus a text rendering.

pub mod bench;
pub mod capture;
pub mod compare;
pub mod demo;
pub mod drr;
pub mod info;
pub mod kinematics;
pub mod multict;
pub mod new_study;
pub mod open;
pub mod rsa;
pub mod scan;
pub mod track;
pub mod truth_frame;
pub mod validate;
