//! `RetargetOptions` across the binding: one table of fields (Python name,
//! value type, place in the core struct) from which both the parsing of the
//! options dict and the defaults dict are generated; the Python dataclass
//! takes its field defaults from the latter, and the core checks the values.
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3::IntoPyObjectExt;

use super::convert::{value_err, Real};
use crate::retarget::{Anchor, Distal, PalmFrame, RetargetOptions};

/// A value type of an option: read from Python (errors name the option)
/// and written back for the defaults.
trait OptionValue: Sized {
    fn read(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Self>;
    fn write(&self, py: Python<'_>) -> PyResult<Py<PyAny>>;
}

impl OptionValue for f64 {
    fn read(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Self> {
        v.extract::<Real>()
            .map(|r| r.0)
            .map_err(|e| value_err(format!("option {key}: expected a real number ({e})")))
    }
    fn write(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.into_py_any(py)
    }
}

impl OptionValue for usize {
    fn read(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Self> {
        v.extract::<usize>()
            .map_err(|_| value_err(format!("option {key}: expected a non-negative integer")))
    }
    fn write(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.into_py_any(py)
    }
}

impl OptionValue for bool {
    fn read(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Self> {
        v.extract::<bool>()
            .map_err(|_| value_err(format!("option {key}: expected a bool")))
    }
    fn write(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.into_py_any(py)
    }
}

/// The wrist: (WRJ2, WRJ1).
impl OptionValue for [f64; 2] {
    fn read(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Self> {
        let w: (Real, Real) = v.extract().map_err(|_| {
            value_err(format!(
                "option {key}: expected two real numbers (WRJ2, WRJ1)"
            ))
        })?;
        Ok([w.0 .0, w.1 .0])
    }
    fn write(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        (self[0], self[1]).into_py_any(py)
    }
}

/// String-valued options: one name table each.
macro_rules! named {
    ($t:ty: $($name:literal => $v:expr),+ $(,)?) => {
        impl OptionValue for $t {
            fn read(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Self> {
                let m: String = v.extract()?;
                match m.as_str() {
                    $($name => Ok($v),)+
                    _ => Err(value_err(format!(
                        "option {key}: expected one of {}, got {m:?}",
                        [$(concat!("'", $name, "'")),+].join(", ")
                    ))),
                }
            }
            fn write(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
                $(if *self == $v { return $name.into_py_any(py); })+
                unreachable!("every variant is named")
            }
        }
    };
}
// the distal modes' names are the spec's (`DISTAL_MODES`)
impl OptionValue for Distal {
    fn read(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m: String = v.extract()?;
        Distal::named(&m).ok_or_else(|| {
            let names: Vec<String> = Distal::ALL
                .iter()
                .map(|d| format!("'{}'", d.name()))
                .collect();
            value_err(format!(
                "option {key}: expected one of {}, got {m:?}",
                names.join(", ")
            ))
        })
    }
    fn write(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.name().into_py_any(py)
    }
}
named!(Anchor: "knuckle" => Anchor::Knuckle, "wrist" => Anchor::Wrist);
named!(PalmFrame: "fit" => PalmFrame::Fit, "paper" => PalmFrame::Paper);

/// The field table: Python name => place in [`RetargetOptions`].
macro_rules! fields {
    ($($name:literal => $($place:ident).+),+ $(,)?) => {
        /// The options dict (Python names) over the defaults; unknown names are an error.
        pub fn parse_options(opts: Option<&Bound<'_, PyDict>>) -> PyResult<RetargetOptions> {
            let mut o = RetargetOptions::default();
            let Some(opts) = opts else { return Ok(o) };
            for (k, v) in opts.iter() {
                let key: String = k.extract()?;
                match key.as_str() {
                    $($name => o.$($place).+ = OptionValue::read(&key, &v)?,)+
                    _ => return Err(value_err(format!("unknown retargeting option {key:?}"))),
                }
            }
            Ok(o)
        }

        /// The default options as a dict (the one source of the Python defaults).
        #[pyfunction]
        pub fn retarget_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
            let o = RetargetOptions::default();
            let d = PyDict::new(py);
            $(d.set_item($name, o.$($place).+.write(py)?)?;)+
            Ok(d)
        }
    };
}
fields! {
    "distal" => distal,
    "distal_angle" => distal_angle,
    "coupling_ratio" => coupling_ratio,
    "wrist" => wrist,
    "tip_weight" => weights.tip,
    "pip_weight" => weights.pip,
    "dip_weight" => weights.dip,
    "mcp_weight" => weights.mcp,
    "direction_weight" => weights.direction,
    "anchor" => anchor,
    "palm_frame" => palm_frame,
    "replace_lengths" => replace_lengths,
    "mirror" => mirror,
    "collision" => solver.collision,
    "collision_margin" => solver.collision_margin,
    "collision_weight" => solver.collision_weight,
    "penetration_tolerance" => solver.penetration_tolerance,
    "restarts" => solver.restarts,
    "max_iterations" => solver.max_iterations,
    "restart_threshold" => solver.restart_threshold,
    "smoothness" => solver.smoothness,
}
