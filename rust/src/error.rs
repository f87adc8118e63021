//! One error type for the core; the Python layer maps it to exceptions.
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    #[error("URDF error: {0}")]
    Urdf(String),
    #[error("unknown link '{0}'")]
    UnknownLink(String),
    #[error("unknown joint '{0}'")]
    UnknownJoint(String),
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
    #[error("{what} contains a non-finite value (NaN or inf) at index {index}")]
    NonFinite { what: String, index: usize },
    #[error("invalid value: {0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, Error>;

/// Rejects NaN/inf so that nothing downstream has to.
pub fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite {
            what: what.to_string(),
            index,
        }),
        None => Ok(()),
    }
}
