//! shadowmap core: hand models, kinematics, collision, retargeting, rendering.
//!
//! Pure Rust; the Python bindings live in [`py`] behind the `python` feature.
pub mod collision;
pub mod error;
pub mod kinematics;
pub mod limits;
pub mod model;
pub mod render;
pub mod retarget;
pub mod spec;

#[cfg(feature = "python")]
mod py;

pub use error::{Error, Result};
pub use kinematics::{Data, Frame};
pub use model::{HandModel, LoadOptions};
