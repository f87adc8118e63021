//! `Retargeter`: BigHand keypoints or robot-frame goals to joint angles.
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple};

use super::collision::{configs, SelfCollision};
use super::convert::{detached, err, f64_array, filled, to_numpy, value_err, Real};
use super::hand::HandModel;
use super::retarget_options::parse_options;
use crate::retarget::{mapping, Diagnostics, Engine, GoalSet as CoreGoalSet, GoalSpec, State};

/// A stateful retargeting solver (warm start across calls). One stream:
/// calls from two threads at once are an error naming it, not a race.
#[pyclass(module = "shadowmap._core", frozen)]
pub struct Retargeter {
    engine: Arc<Engine>,
    stream: Mutex<Stream>,
    /// The goal names as one tuple, made on first use and shared by every
    /// call's diagnostics (a fresh list of strings cost more than a solve's
    /// bookkeeping).
    names: PyOnceLock<Py<PyTuple>>,
}

/// What each call changes: the warm start.
struct Stream {
    state: State,
}

/// Robot-frame goals compiled once by `Retargeter.goals` (links resolved,
/// weights checked, the problem built) for that retargeter's options.
#[pyclass(module = "shadowmap._core", frozen)]
pub struct GoalSet {
    engine: Arc<Engine>,
    set: Arc<CoreGoalSet>,
    /// As `Retargeter::names`.
    names: PyOnceLock<Py<PyTuple>>,
}

#[pymethods]
impl GoalSet {
    /// Per goal: the link name, with `_dir` for a direction goal.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.set.names().to_vec()
    }

    fn __len__(&self) -> usize {
        self.set.len()
    }
}

impl Retargeter {
    fn of(engine: Arc<Engine>) -> Self {
        let state = engine.state();
        Retargeter {
            engine,
            stream: Mutex::new(Stream { state }),
            names: PyOnceLock::new(),
        }
    }

    /// The stream, or an error if another thread is in a call on it.
    fn stream(&self) -> PyResult<MutexGuard<'_, Stream>> {
        match self.stream.try_lock() {
            Ok(s) => Ok(s),
            // Panics are caught inside calls: the state is still whole.
            Err(TryLockError::Poisoned(p)) => Ok(p.into_inner()),
            Err(TryLockError::WouldBlock) => Err(PyRuntimeError::new_err(
                "Retargeter is in use by another thread: a Retargeter is one stream (each \
                 call warm-starts from the last) and is not shareable across threads \
                 concurrently; give each thread its own Retargeter",
            )),
        }
    }
}

/// `names` as a tuple, made once into `cache`.
fn name_tuple<'py>(
    py: Python<'py>,
    cache: &PyOnceLock<Py<PyTuple>>,
    names: &[String],
) -> PyResult<Bound<'py, PyTuple>> {
    let t = cache.get_or_try_init(py, || PyTuple::new(py, names).map(Bound::unbind))?;
    Ok(t.bind(py).clone())
}

/// Diagnostics as a dict of arrays with the batch's leading shape.
fn diag_dict<'py>(
    py: Python<'py>,
    names: Bound<'py, PyTuple>,
    lead: &[usize],
    d: &[Diagnostics],
    res: Vec<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let mut rshape = lead.to_vec();
    rshape.push(names.len());
    out.set_item("goal_names", names)?;
    out.set_item("residuals", to_numpy(py, res, &rshape)?)?;
    out.set_item(
        "cost",
        to_numpy(py, d.iter().map(|x| x.cost).collect(), lead)?,
    )?;
    out.set_item(
        "iterations",
        to_numpy(py, d.iter().map(|x| x.iterations as i64).collect(), lead)?,
    )?;
    out.set_item(
        "converged",
        to_numpy(py, d.iter().map(|x| x.converged).collect(), lead)?,
    )?;
    out.set_item(
        "min_distance",
        to_numpy(py, d.iter().map(|x| x.min_distance).collect(), lead)?,
    )?;
    out.set_item(
        "collision_free",
        to_numpy(py, d.iter().map(|x| x.collision_free).collect(), lead)?,
    )?;
    Ok(out)
}

/// One frame of BigHand keypoints (mm).
type Frame = [[f64; 3]; 21];

/// BigHand keypoints (21, 3) or (N, 21, 3) as frames, with the lead shape.
fn keypoint_frames(bighand_joints: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<Frame>)> {
    let arr = f64_array(bighand_joints, "bighand_joints")?;
    let lead: Vec<usize> = match arr.shape.as_slice() {
        [21, 3] => vec![],
        [n, 21, 3] => vec![*n],
        [.., p, 3] if *p != 21 => {
            return Err(value_err(format!(
                "bighand_joints: expected 21 keypoints (BigHand order), got {p} (shape {:?})",
                arr.shape
            )))
        }
        s => {
            return Err(value_err(format!(
                "bighand_joints: expected shape (21, 3) or (N, 21, 3), got {s:?}"
            )))
        }
    };
    let flat = arr.slice()?;
    let frames: Vec<Frame> = flat
        .chunks(63)
        .map(|c| std::array::from_fn(|i| [c[3 * i], c[3 * i + 1], c[3 * i + 2]]))
        .collect();
    Ok((lead, frames))
}

#[pymethods]
impl Retargeter {
    /// `collision`: a `SelfCollision` of the same hand; `options`: see
    /// `shadowmap.RetargetOptions`.
    #[new]
    #[pyo3(signature = (hand, collision, options=None))]
    fn new(
        py: Python<'_>,
        hand: &HandModel,
        collision: &SelfCollision,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        if !Arc::ptr_eq(&hand.model, &collision.model) {
            return Err(value_err("collision: built from a different hand model"));
        }
        let opts = parse_options(options)?;
        let (model, sc) = (hand.model.clone(), collision.sc.clone());
        let engine = detached(py, || Engine::new(model, sc, opts))?.map_err(err)?;
        Ok(Retargeter::of(Arc::new(engine)))
    }

    /// A new solver sharing this one's model and options, with no warm start.
    fn fresh(&self) -> Self {
        Retargeter::of(self.engine.clone())
    }

    #[getter]
    fn goal_names(&self) -> Vec<String> {
        self.engine.goal_names().to_vec()
    }

    /// The warm start (dof,) or None.
    #[getter]
    fn previous<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<Bound<'py, numpy::PyArrayDyn<f64>>>> {
        let n = self.engine.model.dof();
        let previous = self.stream()?.state.previous.clone();
        previous.map(|p| to_numpy(py, p, &[n])).transpose()
    }

    #[setter]
    fn set_previous(&self, q: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let previous = match q {
            None => None,
            Some(q) => {
                let (lead, arr) = configs(&self.engine.model, q)?;
                if !lead.is_empty() {
                    return Err(value_err(
                        "previous: expected one configuration, got a batch",
                    ));
                }
                let mut v = arr.slice()?.to_vec();
                self.engine.model.clamp(&mut v);
                Some(v)
            }
        };
        self.stream()?.state.set_previous(previous);
        Ok(())
    }

    fn reset(&self) -> PyResult<()> {
        self.stream()?.state.previous = None;
        Ok(())
    }

    /// BigHand keypoints (21, 3) or (N, 21, 3), mm, camera frame, in the
    /// mapping's human palm frame (mm, wrist at the origin), same shape.
    fn palm_keypoints<'py>(
        &self,
        py: Python<'py>,
        bighand_joints: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
        let (lead, frames) = keypoint_frames(bighand_joints)?;
        let mut out = Vec::with_capacity(frames.len() * 63);
        for (i, kp) in frames.iter().enumerate() {
            let p = self
                .engine
                .palm_keypoints(kp)
                .map_err(|e| err(crate::retarget::in_frame(i, e)))?;
            out.extend(p.iter().flatten());
        }
        let mut shape = lead;
        shape.extend([21, 3]);
        to_numpy(py, out, &shape)
    }

    /// BigHand keypoints (21, 3) or (N, 21, 3), mm, camera frame -> joint
    /// angles (24,) or (N, 24), plus a diagnostics dict if asked.
    /// `independent`: every frame solved cold, alone; the warm start is kept.
    #[pyo3(signature = (bighand_joints, return_diagnostics=false, independent=false))]
    fn retarget<'py>(
        &self,
        py: Python<'py>,
        bighand_joints: &Bound<'py, PyAny>,
        return_diagnostics: bool,
        independent: bool,
    ) -> PyResult<Py<PyAny>> {
        let (lead, frames) = keypoint_frames(bighand_joints)?;
        let n = frames.len();
        let (dof, ng) = (self.engine.model.dof(), self.engine.goal_names().len());
        let frame = 63 * 8 + (dof + ng) * 8 + std::mem::size_of::<Diagnostics>();
        crate::limits::check_output("retarget", n, frame, "frame").map_err(err)?;
        let mut q = filled(n * dof, 0.0)?;
        let mut diags = filled(n, Diagnostics::default())?;
        let mut res = filled(n * ng, 0.0)?;
        let engine = self.engine.clone();
        let mut stream = self.stream()?;
        let state = &mut stream.state;
        let (q, diags, res) = detached(py, move || -> crate::Result<_> {
            if independent {
                engine.retarget_each(&frames, &mut q, &mut diags, &mut res)?;
            } else if n == 1 {
                diags[0] = engine.retarget(&frames[0], state, &mut q)?;
                res.copy_from_slice(state.residuals());
            } else if n > 1 {
                engine.retarget_batch(
                    &frames,
                    state.previous.as_deref(),
                    &mut q,
                    &mut diags,
                    &mut res,
                )?;
                state.set_previous(Some(q[(n - 1) * dof..].to_vec()));
            }
            Ok((q, diags, res))
        })?
        .map_err(err)?;
        let mut shape = lead.clone();
        shape.push(dof);
        let q = to_numpy(py, q, &shape)?.into_any();
        if !return_diagnostics {
            return Ok(q.unbind());
        }
        let names = name_tuple(py, &self.names, self.engine.goal_names())?;
        let d = diag_dict(py, names, &lead, &diags, res)?;
        Ok((q, d).into_pyobject(py)?.into_any().unbind())
    }

    /// Compiles robot-frame goals once: `links[i]` gets a position goal, or
    /// a direction goal on its z axis if `directions[i]`, with `weights[i]`.
    fn goals(
        &self,
        py: Python<'_>,
        links: Vec<String>,
        directions: Vec<bool>,
        weights: Vec<Real>,
    ) -> PyResult<GoalSet> {
        let g = links.len();
        if directions.len() != g || weights.len() != g {
            return Err(value_err(format!(
                "goals: {g} links need {g} directions and weights, got {} and {}",
                directions.len(),
                weights.len()
            )));
        }
        let specs: Vec<GoalSpec> = links
            .into_iter()
            .zip(directions)
            .zip(weights)
            .map(|((link, direction), w)| GoalSpec {
                link,
                direction,
                weight: w.0,
            })
            .collect();
        let engine = self.engine.clone();
        let set = detached(py, || engine.goal_set(&specs))?.map_err(err)?;
        Ok(GoalSet {
            engine: self.engine.clone(),
            set: Arc::new(set),
            names: PyOnceLock::new(),
        })
    }

    /// Solves compiled `goals` for `targets` (goals, 3): points (m) or
    /// directions, in `frame` ("palm" or "root"). Warm-starts from the last call.
    #[pyo3(signature = (goals, targets, frame="palm", return_diagnostics=false))]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        goals: &GoalSet,
        targets: &Bound<'py, PyAny>,
        frame: &str,
        return_diagnostics: bool,
    ) -> PyResult<Py<PyAny>> {
        if !Arc::ptr_eq(&goals.engine, &self.engine) {
            return Err(value_err(
                "goals: compiled by another Retargeter (other options or hand); use this one's goals()",
            ));
        }
        let root = match frame {
            "palm" => false,
            "root" => true,
            _ => {
                return Err(value_err(format!(
                    "frame: expected 'palm' or 'root', got {frame:?}"
                )))
            }
        };
        let n = goals.set.len();
        let dof = self.engine.model.dof();
        let mut q = vec![0.0; dof];
        let (d, res) = {
            let fast;
            let slow;
            let (flat, shape): (&[f64], &[usize]) = match targets.cast::<PyArrayDyn<f64>>() {
                // A float64 C-contiguous array is read in place (checked in the core).
                Ok(a) if a.is_c_contiguous() => {
                    fast = a.readonly();
                    (
                        fast.as_slice().map_err(|e| value_err(e.to_string()))?,
                        fast.shape(),
                    )
                }
                _ => {
                    slow = f64_array(targets, "targets")?;
                    (slow.slice()?, &slow.shape[..])
                }
            };
            if shape != [n, 3] {
                return Err(value_err(format!(
                    "targets: {n} goals need shape ({n}, 3), got {shape:?}"
                )));
            }
            // Copied while the GIL is held: Python may write the array meanwhile.
            let flat = flat.to_vec();
            let mut stream = self.stream()?;
            let state = &mut stream.state;
            let (engine, set) = (&*self.engine, &*goals.set);
            let qm = &mut q;
            detached(py, move || {
                let d = engine.solve_set(set, &flat, root, state, qm)?;
                Ok::<_, crate::Error>((d, return_diagnostics.then(|| state.residuals().to_vec())))
            })?
            .map_err(err)?
        };
        let q = to_numpy(py, q, &[dof])?.into_any();
        let Some(res) = res else {
            return Ok(q.unbind());
        };
        let names = name_tuple(py, &goals.names, goals.set.names())?;
        let dg = diag_dict(py, names, &[], &[d], res)?;
        Ok((q, dg).into_pyobject(py)?.into_any().unbind())
    }

    /// The robot's own keypoints in BigHand order, mm, palm frame: (21, 3) or (N, 21, 3).
    fn robot_keypoints<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let model = &self.engine.model;
        let (lead, arr) = configs(model, q)?;
        let qs = arr.slice()?;
        let palm = self.engine.palm;
        let rows = qs.len() / model.dof();
        crate::limits::check_output("robot_keypoints", rows, 63 * 8, "configuration")
            .map_err(err)?;
        let mut out = filled(rows * 63, 0.0)?;
        let out = detached(py, || -> crate::Result<Vec<f64>> {
            let mut data = crate::Data::new(model);
            for (q, o) in qs.chunks(model.dof()).zip(out.chunks_mut(63)) {
                model.forward(q, &mut data);
                let kp = mapping::robot_keypoints(model, palm, &data)?;
                o.iter_mut()
                    .zip(kp.iter().flatten())
                    .for_each(|(o, v)| *o = *v);
            }
            Ok(out)
        })?
        .map_err(err)?;
        let mut shape = lead;
        shape.extend([21, 3]);
        Ok(to_numpy(py, out, &shape)?.into_any().unbind())
    }
}
