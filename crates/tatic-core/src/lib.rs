//! tatic-core: the 1 kHz contact estimator of TATIC (paper Sec. III, Eq. 1-7) in pure Rust.
//!
//! The crate knows nothing of Python; `tatic-py` wraps it. Layout follows Pinocchio: an
//! immutable [`model::Model`] built from a URDF and a reusable [`dynamics::Data`] workspace.
//! [`tcn`] is the intent model's streaming step (semantic rate, not 1 kHz): compiled here so
//! the daemon's per-step inference is one call; [`forest`] is the trees engine's.

// Indexed loops read like the equations they implement; iterator chains would not.
#![allow(clippy::needless_range_loop)]

pub mod dynamics;
pub mod error;
pub mod estimator;
pub mod fit;
pub mod forest;
pub mod model;
pub mod robot_file;
pub mod signal;
pub mod spatial;
pub mod surface;
pub mod tcn;
pub mod urdf;

pub use dynamics::Data;
pub use error::{Error, Result};
pub use model::Model;
