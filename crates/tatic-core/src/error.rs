//! One error type for the core; the bindings map every variant to `ValueError`.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("URDF: {0}")]
    Urdf(String),
    #[error("robot model: {0}")]
    Model(String),
    #[error("unknown link '{0}'")]
    UnknownLink(String),
    #[error("link index {index} out of range (robot has {n} links)")]
    LinkIndex { index: i64, n: usize },
    #[error("{what}: expected {expected} values, got {got}")]
    Shape { what: String, expected: usize, got: usize },
    #[error("{0} contains NaN or Inf")]
    NonFinite(String),
    #[error("config: {0}")]
    Config(String),
    #[error("{0}")]
    Input(String),
    #[error("TCN weights: {0}")]
    Weights(String),
}

pub type Result<T> = std::result::Result<T, Error>;

/// Rejects NaN/Inf early so nothing downstream has to reason about them.
pub fn check_finite(what: &str, xs: &[f64]) -> Result<()> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite(what.to_string()))
    }
}

pub fn check_len(what: &str, xs: &[f64], expected: usize) -> Result<()> {
    if xs.len() == expected {
        Ok(())
    } else {
        Err(Error::Shape { what: what.to_string(), expected, got: xs.len() })
    }
}
