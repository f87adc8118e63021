//! `SelfCollision`: checked link pairs and signed distances of a hand model.
use std::sync::Arc;

use pyo3::prelude::*;
use rayon::prelude::*;

use super::convert::{detached, err, f64_array, rows_of, to_numpy, value_err, F64Array, Real};
use super::hand::HandModel;
use crate::collision::{SafetyOptions, SelfCollision as Core};
use crate::kinematics::Data;
use crate::model::HandModel as Model;

/// Self-collision of a hand: built once, immutable.
#[pyclass(module = "shadowmap._core", frozen)]
pub struct SelfCollision {
    pub model: Arc<Model>,
    pub sc: Arc<Core>,
}

fn link_pair_names(
    model: &Model,
    pairs: impl Iterator<Item = (usize, usize)>,
) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    for (a, b) in pairs {
        let p = (model.links[a].name.clone(), model.links[b].name.clone());
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out
}

/// Validated joint rows of `q`: (batch dims, array).
pub fn configs<'py>(model: &Model, q: &Bound<'py, PyAny>) -> PyResult<(Vec<usize>, F64Array<'py>)> {
    let arr = f64_array(q, "q")?;
    let (lead, _) = rows_of(
        &arr.shape,
        model.dof(),
        "q",
        "joint values in joint_names order",
    )?;
    Ok((lead, arr))
}

#[pymethods]
impl SelfCollision {
    #[new]
    fn new(py: Python<'_>, hand: &HandModel) -> PyResult<Self> {
        let model = hand.model.clone();
        let sc = detached(py, || Core::new(&model))?.map_err(err)?;
        Ok(SelfCollision {
            model,
            sc: Arc::new(sc),
        })
    }

    /// The checked link pairs (one entry per link pair).
    #[getter]
    fn pairs(&self) -> Vec<(String, String)> {
        link_pair_names(
            &self.model,
            (0..self.sc.pairs.len()).map(|p| self.sc.pair_links(p)),
        )
    }

    /// The exempt link pairs (neighbours, and pairs touching at the zero pose).
    #[getter]
    fn allowed(&self) -> Vec<(String, String)> {
        link_pair_names(&self.model, self.sc.allowed.iter().copied())
    }

    /// Smallest signed distance (m, negative = penetration depth) over the
    /// checked pairs: a float for q (dof,), an array for (N, dof).
    fn min_distance<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let (lead, arr) = configs(&self.model, q)?;
        let qs = arr.slice()?;
        let (model, sc) = (&self.model, &self.sc);
        let dof = model.dof();
        let out = detached(py, || {
            qs.par_chunks(dof)
                .map_init(
                    || (Data::new(model), sc.workspace()),
                    |(data, ws), q| sc.min_distance_at(model, q, data, ws),
                )
                .collect::<Vec<f64>>()
        })?;
        if lead.is_empty() {
            return Ok(out[0].into_pyobject(py)?.into_any().unbind());
        }
        Ok(to_numpy(py, out, &lead)?.into_any().unbind())
    }

    /// Pairs closer than `margin` at q (dof,): (link, link, distance), closest first.
    #[pyo3(signature = (q, margin=Real(0.0)))]
    fn contacts(&self, q: &Bound<'_, PyAny>, margin: Real) -> PyResult<Vec<(String, String, f64)>> {
        let margin = margin.0;
        if !margin.is_finite() {
            return Err(value_err(format!("margin must be finite, got {margin}")));
        }
        let (lead, arr) = configs(&self.model, q)?;
        if !lead.is_empty() {
            return Err(value_err(format!(
                "q: self_collision takes one configuration of shape ({},), got a batch",
                self.model.dof()
            )));
        }
        let q = arr.slice()?;
        let mut data = Data::new(&self.model);
        let mut ws = self.sc.workspace();
        self.model.forward(q, &mut data);
        self.sc.pose(&data, &mut ws);
        let mut found = Vec::new();
        self.sc.distances(&ws, margin, |_| true, &mut found);
        found.sort_by(|a, b| a.sep.distance.total_cmp(&b.sep.distance));
        Ok(found
            .iter()
            .map(|d| {
                let (a, b) = self.sc.pair_names(d.pair);
                (a.to_string(), b.to_string(), d.sep.distance)
            })
            .collect())
    }

    /// Nearest pose within limits free of self-collision: (q_safe, ok) for
    /// q (dof,), or arrays for (N, dof). `margin`: pairs closer than this are
    /// pushed apart; `tolerance`: the deepest penetration counted as free.
    /// Options left out are `SafetyOptions::default()`'s.
    #[pyo3(signature = (q, margin=None, tolerance=None, max_iterations=None))]
    fn make_safe<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        margin: Option<Real>,
        tolerance: Option<Real>,
        max_iterations: Option<usize>,
    ) -> PyResult<Py<PyAny>> {
        let d = SafetyOptions::default();
        let opts = SafetyOptions {
            margin: margin.map_or(d.margin, |m| m.0),
            tolerance: tolerance.map_or(d.tolerance, |t| t.0),
            max_iterations: max_iterations.unwrap_or(d.max_iterations),
        };
        opts.check().map_err(err)?;
        let (lead, arr) = configs(&self.model, q)?;
        let mut qs = arr.slice()?.to_vec();
        let (model, sc) = (&*self.model, &*self.sc);
        let dof = model.dof();
        let ok = detached(py, || {
            qs.par_chunks_mut(dof)
                .map_init(
                    || sc.safety_workspace(model),
                    |sw, q| sc.make_safe(model, q, &opts, sw),
                )
                .collect::<Vec<bool>>()
        })?;
        let mut shape = lead.clone();
        shape.push(dof);
        let q = to_numpy(py, qs, &shape)?.into_any();
        if lead.is_empty() {
            return Ok((q, ok[0]).into_pyobject(py)?.into_any().unbind());
        }
        Ok((q, to_numpy(py, ok, &lead)?)
            .into_pyobject(py)?
            .into_any()
            .unbind())
    }

    fn __repr__(&self) -> String {
        format!(
            "SelfCollision(pairs={}, allowed={})",
            self.sc.pairs.len(),
            self.sc.allowed.len()
        )
    }
}
