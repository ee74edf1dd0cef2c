//! biplane: 3D bone motion from biplane X-ray video by intensity-based 2D-3D registration.
//!
//! The library holds the data model ([`model`]), the readers and writers of the file formats
//! a biplane study is made of ([`io`]), the use-cases both front ends share (e.g.
//! [`kinematics::report`]), the commands behind the `biplane` binary ([`cli`]), and, with the
//! `gui` feature (default), the desktop app (`app`, egui). Conventions (frames, units, the
//! pose and camera models) are in `docs/ARCHITECTURE.md`; in short: millimetres and degrees at
//! every interface, poses are rigid CT -> lab transforms in f64, cameras are OpenCV pinholes.

#![forbid(unsafe_code)]

#[cfg(feature = "gui")]
pub mod app;
pub mod calibrate;
pub mod cli;
pub mod drr;
pub mod error;
pub mod io;
pub mod kinematics;
pub mod metric;
pub mod model;
pub mod optim;
pub mod phantom;
pub mod rsa;
pub mod track;
pub mod validation;
