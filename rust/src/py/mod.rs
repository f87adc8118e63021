//! Thin pyo3 layer over the core: validation, NumPy conversion, GIL release.
//! Each concept has its own file; this one registers them as `shadowmap._core`.
mod collision;
pub mod convert;
mod hand;
mod render;
mod retarget;
mod retarget_options;
mod spec;

use pyo3::prelude::*;

pyo3::create_exception!(
    _core,
    ShadowmapError,
    pyo3::exceptions::PyValueError,
    "Invalid input or model (names what is wrong and where)."
);

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ShadowmapError", m.py().get_type::<ShadowmapError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    spec::register(m)?;
    m.add("SHADOW_HAND_URDF", crate::model::SHADOW_HAND_URDF)?;
    m.add_class::<hand::HandModel>()?;
    m.add_class::<collision::SelfCollision>()?;
    m.add_class::<retarget::Retargeter>()?;
    m.add_class::<retarget::GoalSet>()?;
    m.add_function(wrap_pyfunction!(retarget_options::retarget_defaults, m)?)?;
    render::register(m)?;
    Ok(())
}
