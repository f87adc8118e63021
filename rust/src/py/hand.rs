//! `HandModel`: a URDF hand model with forward kinematics and Jacobians.
use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::Vector3;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyString;

use super::convert::{
    detached, err, f64_array, filled, rows_of, to_numpy, value_err, F64Array, Real,
};
use crate::kinematics::{Data, Frame};
use crate::model::{HandModel as Model, LoadOptions};

/// A hand (or any tree robot) loaded from a URDF; immutable and shareable.
#[pyclass(module = "shadowmap._core", subclass, frozen)]
pub struct HandModel {
    pub model: Arc<Model>,
}

impl HandModel {
    /// Link indices of a name or a sequence of names, without copying the
    /// names (a list of one name repeated is small; its copies need not be).
    pub fn links_of(&self, links: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
        let bad = || value_err("links: expected a link name or a sequence of link names");
        let index = |item: &Bound<'_, PyAny>| -> PyResult<usize> {
            let name = item.cast::<PyString>().map_err(|_| bad())?.to_cow()?;
            self.model.link_index(&name).map_err(err)
        };
        if links.is_instance_of::<PyString>() {
            return Ok(vec![index(links)?]);
        }
        let items: Vec<Bound<'_, PyAny>> = links.extract().map_err(|_| bad())?;
        items.iter().map(index).collect()
    }

    pub fn frame_of(&self, frame: Option<&str>) -> PyResult<Frame> {
        match frame {
            None => Ok(Frame::Root),
            Some(name) => Ok(Frame::Link(self.model.link_index(name).map_err(err)?)),
        }
    }

    /// Validated joint rows of `q`: (batch dims, flat values).
    pub fn configs<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<(Vec<usize>, F64Array<'py>)> {
        let arr = f64_array(q, "q")?;
        let (lead, _) = rows_of(
            &arr.shape,
            self.model.dof(),
            "q",
            "joint values in joint_names order",
        )?;
        Ok((lead, arr))
    }
}

#[pymethods]
impl HandModel {
    /// `urdf`: a path to a URDF file or URDF XML text; None loads the bundled
    /// Shadow hand. `package_paths`: directories searched for `package://` meshes.
    #[new]
    #[pyo3(signature = (urdf=None, package_paths=Vec::new()))]
    fn new(
        py: Python<'_>,
        urdf: Option<&Bound<'_, PyAny>>,
        package_paths: Vec<PathBuf>,
    ) -> PyResult<Self> {
        let opts = LoadOptions {
            package_paths,
            base_dir: None,
        };
        let model = match urdf {
            None => Model::from_urdf_str(crate::model::SHADOW_HAND_URDF, &opts),
            Some(obj) => {
                let text: Option<String> = obj
                    .extract::<String>()
                    .ok()
                    .filter(|s| s.trim().is_empty() || s.trim_start().starts_with('<'));
                match text {
                    Some(xml) => py.detach(|| Model::from_urdf_str(&xml, &opts)),
                    None => {
                        let path: PathBuf = obj
                            .extract()
                            .map_err(|_| value_err("urdf: expected a path or URDF XML text"))?;
                        py.detach(|| Model::from_urdf_file(&path, &opts))
                    }
                }
            }
        }
        .map_err(err)?;
        Ok(HandModel {
            model: Arc::new(model),
        })
    }

    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }

    #[getter]
    fn dof(&self) -> usize {
        self.model.dof()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.dof_names.clone()
    }

    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.model.links.iter().map(|l| l.name.clone()).collect()
    }

    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        to_numpy(py, self.model.lower.clone(), &[self.model.dof()])
    }

    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        to_numpy(py, self.model.upper.clone(), &[self.model.dof()])
    }

    /// Velocity limit per dof, rad/s, from the URDF (1.0 where none is declared).
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        to_numpy(py, self.model.velocity.clone(), &[self.model.dof()])
    }

    /// Geometry the URDF names but that could not be loaded, one line each.
    #[getter]
    fn geometry_warnings(&self) -> Vec<String> {
        self.model.geometry_warnings.clone()
    }

    /// Joint name prefix of a Shadow hand URDF (`""`, `"rh_"`), None otherwise.
    #[getter]
    fn shadow_prefix(&self) -> Option<String> {
        self.model.shadow_prefix.clone()
    }

    /// Positions of `links` in `frame` (a link name; None = root): (..., L, 3).
    #[pyo3(signature = (q, links, frame=None))]
    fn link_positions<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        links: &Bound<'py, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        self.batch(py, q, links, frame, &[3], Model::link_positions_batch)
    }

    /// Homogeneous poses of `links` in `frame`: (..., L, 4, 4).
    #[pyo3(signature = (q, links, frame=None))]
    fn link_poses<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        links: &Bound<'py, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        self.batch(py, q, links, frame, &[4, 4], Model::link_poses_batch)
    }

    /// Geometric Jacobian of `link`'s origin, (6, dof): rows 0-2 d(position)/dq,
    /// rows 3-5 the angular velocity per unit joint rate, both in `frame`.
    #[pyo3(signature = (q, link, frame=None))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &str,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (lin, ang) = self.jacobian_parts(q, link, frame)?;
        let dof = self.model.dof();
        let mut out = vec![0.0; 6 * dof];
        for d in 0..dof {
            for r in 0..3 {
                out[r * dof + d] = lin[d][r];
                out[(r + 3) * dof + d] = ang[d][r];
            }
        }
        to_numpy(py, out, &[6, dof])
    }

    /// Jacobian (3, dof) of the link-fixed unit direction `axis` (in the
    /// link's own frame, default its z axis) as seen in `frame`.
    #[pyo3(signature = (q, link, axis=(Real(0.0), Real(0.0), Real(1.0)), frame=None))]
    fn direction_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &str,
        axis: (Real, Real, Real),
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let axis = (axis.0 .0, axis.1 .0, axis.2 .0);
        let a = Vector3::new(axis.0, axis.1, axis.2);
        if !a.iter().all(|v| v.is_finite()) || a.norm() < 1e-12 {
            return Err(value_err(format!(
                "axis must be a finite non-zero vector, got {axis:?}"
            )));
        }
        let (_, ang) = self.jacobian_parts(q, link, frame)?;
        let mut data = Data::new(&self.model);
        let (_, arr) = self.configs(q)?;
        self.model.forward(arr.slice()?, &mut data);
        let l = self.model.link_index(link).map_err(err)?;
        let rot = match self.frame_of(frame)? {
            Frame::Root => data.poses[l].rotation,
            Frame::Link(f) => data.poses[f].rotation.inverse() * data.poses[l].rotation,
        };
        let v = rot * a.normalize();
        let dof = self.model.dof();
        let mut out = vec![0.0; 3 * dof];
        for d in 0..dof {
            let c = ang[d].cross(&v);
            for r in 0..3 {
                out[r * dof + d] = c[r];
            }
        }
        to_numpy(py, out, &[3, dof])
    }

    fn __repr__(&self) -> String {
        format!(
            "HandModel(name={:?}, dof={}, links={})",
            self.model.name,
            self.model.dof(),
            self.model.links.len()
        )
    }
}

/// A batch kernel: rows of q, link indices, frame, output (rows x links x item).
type BatchFn = fn(&Model, &[f64], &[usize], Frame, &mut [f64]);

impl HandModel {
    /// Runs a batch kernel over validated input, GIL released: (..., L, *item).
    fn batch<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        links: &Bound<'py, PyAny>,
        frame: Option<&str>,
        item: &[usize],
        kernel: BatchFn,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let ids = self.links_of(links)?;
        let frame = self.frame_of(frame)?;
        let (lead, arr) = self.configs(q)?;
        let qs = arr.slice()?;
        let rows: usize = lead.iter().product();
        let width = ids.len() * item.iter().product::<usize>();
        let what = "link_positions/link_poses";
        crate::limits::check_output(what, rows, width * 8, "configuration").map_err(err)?;
        let mut out = filled(rows * width, 0.0)?;
        let model = &self.model;
        let out = detached(py, || {
            kernel(model, qs, &ids, frame, &mut out);
            out
        })?;
        let mut shape = lead;
        shape.push(ids.len());
        shape.extend_from_slice(item);
        to_numpy(py, out, &shape)
    }
}

/// One 3-vector per degree of freedom.
type Columns = Vec<Vector3<f64>>;

impl HandModel {
    /// Linear and angular Jacobian columns of `link` for one configuration, in `frame`.
    fn jacobian_parts(
        &self,
        q: &Bound<'_, PyAny>,
        link: &str,
        frame: Option<&str>,
    ) -> PyResult<(Columns, Columns)> {
        let (lead, arr) = self.configs(q)?;
        let qs = arr.slice()?;
        if !lead.is_empty() {
            return Err(value_err(format!(
                "q: the Jacobian takes one configuration of shape ({},), got a batch",
                self.model.dof()
            )));
        }
        let l = self.model.link_index(link).map_err(err)?;
        let frame = self.frame_of(frame)?;
        let m = &self.model;
        let mut data = Data::new(m);
        m.forward(qs, &mut data);
        let p = data.poses[l].translation.vector;
        let mut lin = vec![Vector3::zeros(); m.dof()];
        let mut ang = vec![Vector3::zeros(); m.dof()];
        m.point_jacobian(&data, l, &p, &mut lin);
        m.angular_jacobian(&data, l, &mut ang);
        if let Frame::Link(f) = frame {
            // Relative motion: subtract how the frame link itself moves at p.
            let mut flin = vec![Vector3::zeros(); m.dof()];
            let mut fang = vec![Vector3::zeros(); m.dof()];
            m.point_jacobian(&data, f, &p, &mut flin);
            m.angular_jacobian(&data, f, &mut fang);
            let r = data.poses[f].rotation.inverse();
            for d in 0..m.dof() {
                lin[d] = r * (lin[d] - flin[d]);
                ang[d] = r * (ang[d] - fang[d]);
            }
        }
        Ok((lin, ang))
    }
}
