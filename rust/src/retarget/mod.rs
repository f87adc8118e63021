//! Human keypoints to Shadow joint angles: TeachNet's mapping and a
//! collision-aware, box-constrained Levenberg-Marquardt solver.
//!
//! [`Engine`] is immutable (model, collision set, mapping, problem
//! structure) and shared across threads; [`State`] is per-thread scratch
//! plus the warm start; [`Retargeter`] pairs them for a stream. Robot-frame
//! goals are compiled once into a [`GoalSet`].
mod goals;
pub(crate) mod lm;
pub mod mapping;
pub mod problem;
mod solver;

use std::sync::Arc;

use nalgebra::Vector3;
use rayon::prelude::*;

use crate::collision::{SafetyOptions, SelfCollision};
use crate::error::{Error, Result};
use crate::model::HandModel;
use crate::spec::{DistalRole, DISTAL_JOINTS, DISTAL_MODES, WRIST_JOINTS};
pub use goals::{link_length, GoalSet, GoalSpec};
pub use mapping::{check_keypoints, Anchor, PalmFrame, Weights};
pub use problem::{Goal, GoalKind, Problem};
pub use solver::{Report, SolverSettings};
use solver::{Scratch, Solver};

/// How distal joints (J1) move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Distal {
    /// Held at `distal_angle` (TeachNet's stiff BioTac fingertips), thumb too.
    Fixed,
    /// FF/MF/RF/LF: `J1 = coupling_ratio * J2` (one tendon, J1 <= J2 for a
    /// ratio <= 1); THJ1 held at `distal_angle` as in TeachNet: from the short
    /// distal segment its label is the least stable of all (docs/mapping.md).
    Coupled,
    Free,
}

impl Distal {
    /// Every mode, in [`DISTAL_MODES`] order.
    pub const ALL: [Distal; 3] = [Distal::Fixed, Distal::Coupled, Distal::Free];

    /// What this mode does with each finger's J1 (its row of
    /// [`DISTAL_MODES`], which lists the modes in this enum's order).
    pub fn roles(self) -> [DistalRole; 5] {
        DISTAL_MODES[self as usize].1
    }

    /// The mode's name in the spec (and the options).
    pub fn name(self) -> &'static str {
        DISTAL_MODES[self as usize].0
    }

    /// The mode named `name`, if any.
    pub fn named(name: &str) -> Option<Distal> {
        Distal::ALL.into_iter().find(|d| d.name() == name)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct RetargetOptions {
    pub distal: Distal,
    pub distal_angle: f64,
    pub coupling_ratio: f64,
    /// WRJ2, WRJ1 (rad), held.
    pub wrist: [f64; 2],
    pub weights: Weights,
    pub anchor: Anchor,
    pub palm_frame: PalmFrame,
    pub replace_lengths: bool,
    /// Mirror camera x first (a left hand in, a right Shadow hand out).
    pub mirror: bool,
    pub solver: SolverSettings,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions {
            // The real hand's coupling (J1 <= J2; docs/mapping.md), not TeachNet's stiff J1.
            distal: Distal::Coupled,
            distal_angle: 0.3491,
            coupling_ratio: 1.0,
            wrist: [0.0, 0.0],
            weights: Weights {
                tip: 1.0,
                pip: 0.2,
                dip: 0.0,
                mcp: 0.2,
                direction: 0.2,
            },
            anchor: Anchor::Knuckle,
            palm_frame: PalmFrame::Fit,
            replace_lengths: true,
            mirror: false,
            solver: SolverSettings {
                max_iterations: 100,
                restarts: 8,
                restart_threshold: 0.002,
                collision: true,
                // the collision module's projection defaults, one source
                collision_margin: SafetyOptions::default().margin,
                collision_weight: 10.0,
                penetration_tolerance: SafetyOptions::default().tolerance,
                smoothness: 1e-5,
            },
        }
    }
}

/// Per-frame diagnostics; the per-goal residuals are in [`State::residuals`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Diagnostics {
    pub cost: f64,
    pub iterations: usize,
    pub converged: bool,
    pub min_distance: f64,
    pub collision_free: bool,
}

/// Frames per warm-started run in a batch (fixed, for determinism).
pub const BATCH_CHUNK: usize = 256;

/// Everything fixed for a model and options; shareable across threads.
pub struct Engine {
    pub model: Arc<HandModel>,
    pub collision: Arc<SelfCollision>,
    pub opts: RetargetOptions,
    pub palm: usize,
    mapping: mapping::Mapping,
    problem: Problem,
    /// Wrist and fixed distal values; variables are overwritten.
    base: Vec<f64>,
    /// Per dof: solved (not held, not tied); and the (J1, J2, ratio) ties.
    free: Vec<bool>,
    ties: Vec<(usize, usize, f64)>,
    /// The palm in the root frame: fixed while the wrist is held.
    palm_pose: nalgebra::Isometry3<f64>,
    /// Unique per engine: the goal sets it compiled carry it.
    id: u64,
}

static NEXT_ENGINE: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

fn check_options(o: &RetargetOptions) -> Result<()> {
    let w = &o.weights;
    let named = [
        ("distal_angle", o.distal_angle),
        ("coupling_ratio", o.coupling_ratio),
        ("wrist[0]", o.wrist[0]),
        ("wrist[1]", o.wrist[1]),
        ("collision_margin", o.solver.collision_margin),
        ("collision_weight", o.solver.collision_weight),
        ("penetration_tolerance", o.solver.penetration_tolerance),
        ("restart_threshold", o.solver.restart_threshold),
        ("smoothness", o.solver.smoothness),
    ];
    for (n, v) in named {
        if !v.is_finite() {
            return Err(Error::Invalid(format!(
                "option {n} must be finite, got {v}"
            )));
        }
    }
    for (n, v) in [
        ("tip", w.tip),
        ("pip", w.pip),
        ("dip", w.dip),
        ("mcp", w.mcp),
        ("direction", w.direction),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Invalid(format!(
                "weight {n} must be finite and >= 0, got {v}"
            )));
        }
    }
    // Negative values flip these into rewards or make "collision-free" stricter than touching.
    for (n, v) in [
        ("collision_margin", o.solver.collision_margin),
        ("collision_weight", o.solver.collision_weight),
        ("penetration_tolerance", o.solver.penetration_tolerance),
        ("restart_threshold", o.solver.restart_threshold),
        ("smoothness", o.solver.smoothness),
    ] {
        if v < 0.0 {
            return Err(Error::Invalid(format!("option {n} must be >= 0, got {v}")));
        }
    }
    if !(o.coupling_ratio > 0.0 && o.coupling_ratio <= 1.0) {
        return Err(Error::Invalid(format!(
            "coupling_ratio must be in (0, 1] so that J1 <= J2, got {}",
            o.coupling_ratio
        )));
    }
    if o.solver.max_iterations == 0 {
        return Err(Error::Invalid("max_iterations must be at least 1".into()));
    }
    Ok(())
}

impl Engine {
    pub fn new(
        model: Arc<HandModel>,
        collision: Arc<SelfCollision>,
        opts: RetargetOptions,
    ) -> Result<Self> {
        check_options(&opts)?;
        let m = &*model;
        let palm = m.link_index("palm")?;
        let mut base = vec![0.0; m.dof()];
        let mut free = vec![true; m.dof()];
        let mut ties = Vec::new();
        for (k, name) in WRIST_JOINTS.iter().enumerate() {
            let d = m.dof_index(name)?;
            base[d] = opts.wrist[k];
            free[d] = false;
        }
        for ((j1, j2), role) in DISTAL_JOINTS.iter().zip(opts.distal.roles()) {
            let (d1, d2) = (m.dof_index(j1)?, m.dof_index(j2)?);
            match role {
                DistalRole::Held => {
                    base[d1] = opts.distal_angle;
                    free[d1] = false;
                }
                DistalRole::FollowsJ2 => {
                    free[d1] = false;
                    ties.push((d1, d2, opts.coupling_ratio));
                }
                DistalRole::Solved => {}
            }
        }
        for d in 0..m.dof() {
            if !free[d] && (base[d] < m.lower[d] || base[d] > m.upper[d]) {
                return Err(Error::Invalid(format!(
                    "{} held at {} is outside its limits [{}, {}]",
                    m.dof_names[d], base[d], m.lower[d], m.upper[d]
                )));
            }
        }
        let mut q_ref = base.clone();
        q_ref.iter_mut().zip(&free).for_each(|(v, f)| {
            if *f {
                *v = 0.0;
            }
        });
        m.clamp(&mut q_ref);
        let mopts = mapping::MappingOptions {
            weights: opts.weights,
            anchor: opts.anchor,
            replace_lengths: opts.replace_lengths,
            fixed_distal: opts.distal == Distal::Fixed,
            mirror: opts.mirror,
            frame: opts.palm_frame,
        };
        let mapping = mapping::Mapping::new(m, palm, &q_ref, &mopts)?;
        let problem = Problem::new(m, mapping.goals.clone(), &free, &ties);
        let mut data = crate::Data::new(m);
        m.forward(&q_ref, &mut data);
        let palm_pose = data.poses[palm];
        Ok(Engine {
            id: NEXT_ENGINE.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            palm_pose,
            model,
            collision,
            opts,
            palm,
            mapping,
            problem,
            base,
            free,
            ties,
        })
    }

    /// The goal structure solved for BigHand keypoints.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    /// The held values (wrist, fixed distal joints) of every dof.
    pub fn base(&self) -> &[f64] {
        &self.base
    }

    pub fn goal_names(&self) -> &[String] {
        &self.mapping.names
    }

    pub fn state(&self) -> State {
        State {
            ws: lm::Workspace::new(&self.model, &self.collision),
            sx: Scratch::default(),
            targets: vec![Vector3::zeros(); self.problem.goals.len()],
            residuals: Vec::with_capacity(self.problem.goals.len()),
            custom: Vec::new(),
            previous: None,
        }
    }

    fn solver(&self) -> Solver<'_> {
        Solver {
            model: &self.model,
            sc: &self.collision,
            settings: &self.opts.solver,
        }
    }

    /// One frame of BigHand keypoints (mm, camera frame) to joint angles.
    pub fn retarget(
        &self,
        kp: &[[f64; 3]; 21],
        st: &mut State,
        q: &mut [f64],
    ) -> Result<Diagnostics> {
        check_keypoints(kp)?;
        self.mapping.targets(kp, &mut st.targets);
        self.palm_to_root(&self.problem, &mut st.targets);
        let targets = std::mem::take(&mut st.targets);
        let d = self.run(&self.problem, &targets, st, q);
        st.targets = targets;
        Ok(d)
    }

    /// One frame of BigHand keypoints (mm, camera frame) in the mapping's
    /// human palm frame (mm, wrist at the origin).
    pub fn palm_keypoints(&self, kp: &[[f64; 3]; 21]) -> Result<[[f64; 3]; 21]> {
        check_keypoints(kp)?;
        Ok(self.mapping.palm_keypoints(kp).map(|v| (v * 1e3).into()))
    }

    /// Solves `problem` (built on this engine's fixed dofs) for `targets`.
    fn run(
        &self,
        p: &Problem,
        targets: &[Vector3<f64>],
        st: &mut State,
        q: &mut [f64],
    ) -> Diagnostics {
        st.ws.q.copy_from_slice(&self.base);
        let warm = st.previous.is_some();
        if let Some(prev) = &st.previous {
            for v in &p.vars {
                st.ws.q[v.dof] = prev[v.dof];
            }
        }
        let rep = self
            .solver()
            .solve(p, targets, warm, &mut st.ws, &mut st.sx);
        q.copy_from_slice(&st.ws.q);
        let data = &st.ws.data;
        st.residuals.clear();
        st.residuals
            .extend(p.goals.iter().zip(targets).map(|(g, t)| {
                let pose = data.poses[g.link];
                match g.kind {
                    GoalKind::Position => (pose.translation.vector - t).norm(),
                    GoalKind::Direction { axis, .. } => (pose.rotation * axis).angle(t),
                }
            }));
        match &mut st.previous {
            Some(prev) => prev.copy_from_slice(q),
            None => st.previous = Some(q.to_vec()),
        }
        Diagnostics {
            cost: rep.cost,
            iterations: rep.iterations,
            converged: rep.converged,
            min_distance: rep.min_distance,
            collision_free: rep.collision_free,
        }
    }

    /// Robot-frame goals: a problem with this engine's fixed dofs.
    pub fn problem_for(&self, goals: Vec<Goal>) -> Problem {
        Problem::new(&self.model, goals, &self.free, &self.ties)
    }

    /// Palm-frame targets to the root frame the solver works in.
    fn palm_to_root(&self, p: &Problem, targets: &mut [Vector3<f64>]) {
        let palm = &self.palm_pose;
        for (g, t) in p.goals.iter().zip(targets.iter_mut()) {
            *t = match g.kind {
                GoalKind::Position => palm.transform_point(&(*t).into()).coords,
                GoalKind::Direction { .. } => palm.rotation * *t,
            };
        }
    }

    /// A batch: fixed chunks solved in parallel, each warm-started along the
    /// sequence (the first from `previous`, others cold), so results do not
    /// depend on the thread count. Fills `out` (N x dof), `diags` (N) and
    /// `residuals` (N x goals). Errors name the frame.
    pub fn retarget_batch(
        &self,
        kps: &[[[f64; 3]; 21]],
        previous: Option<&[f64]>,
        out: &mut [f64],
        diags: &mut [Diagnostics],
        residuals: &mut [f64],
    ) -> Result<()> {
        self.retarget_chunked(kps, previous, out, diags, residuals, BATCH_CHUNK)
    }

    /// A batch with every frame solved cold and alone (deterministic
    /// restarts, no warm start), so that each result depends on its own
    /// keypoints only: what dataset labels need. Same outputs as
    /// [`Engine::retarget_batch`].
    pub fn retarget_each(
        &self,
        kps: &[[[f64; 3]; 21]],
        out: &mut [f64],
        diags: &mut [Diagnostics],
        residuals: &mut [f64],
    ) -> Result<()> {
        for (i, kp) in kps.iter().enumerate() {
            check_keypoints(kp).map_err(|e| in_frame(i, e))?;
        }
        let (n, ng) = (self.model.dof(), self.problem.goals.len());
        kps.par_iter()
            .zip(out.par_chunks_mut(n))
            .zip(diags.par_iter_mut())
            .zip(residuals.par_chunks_mut(ng))
            .enumerate()
            .try_for_each_init(
                || self.state(),
                |st, (i, (((kp, q), dg), res))| {
                    st.previous = None;
                    *dg = self.retarget(kp, st, q).map_err(|e| in_frame(i, e))?;
                    res.copy_from_slice(&st.residuals);
                    Ok(())
                },
            )
    }

    fn retarget_chunked(
        &self,
        kps: &[[[f64; 3]; 21]],
        previous: Option<&[f64]>,
        out: &mut [f64],
        diags: &mut [Diagnostics],
        residuals: &mut [f64],
        chunk: usize,
    ) -> Result<()> {
        for (i, kp) in kps.iter().enumerate() {
            check_keypoints(kp).map_err(|e| in_frame(i, e))?;
        }
        let (n, ng) = (self.model.dof(), self.problem.goals.len());
        kps.par_chunks(chunk)
            .zip(out.par_chunks_mut(chunk * n))
            .zip(diags.par_chunks_mut(chunk))
            .zip(residuals.par_chunks_mut(chunk * ng))
            .enumerate()
            .try_for_each(|(c, (((kp, q), dg), res))| {
                let mut st = self.state();
                if c == 0 {
                    st.previous = previous.map(<[f64]>::to_vec);
                }
                for (k, kp) in kp.iter().enumerate() {
                    dg[k] = self
                        .retarget(kp, &mut st, &mut q[k * n..(k + 1) * n])
                        .map_err(|e| in_frame(c * chunk + k, e))?;
                    res[k * ng..(k + 1) * ng].copy_from_slice(&st.residuals);
                }
                Ok(())
            })
    }
}

/// The error of frame `i` of a batch, saying so.
pub(crate) fn in_frame(i: usize, e: Error) -> Error {
    match e {
        Error::Invalid(m) => Error::Invalid(format!("frame {i}: {m}")),
        other => Error::Invalid(format!("frame {i}: {other}")),
    }
}

/// Per-thread scratch and the warm start.
#[derive(Debug, Clone)]
pub struct State {
    ws: lm::Workspace,
    sx: Scratch,
    targets: Vec<Vector3<f64>>,
    residuals: Vec<f64>,
    /// Root-frame targets of the last [`GoalSet`] solve.
    custom: Vec<Vector3<f64>>,
    pub previous: Option<Vec<f64>>,
}

impl State {
    /// Sets the warm start from outside the stream (forgetting what the
    /// solver remembered of the stream's basins).
    pub fn set_previous(&mut self, q: Option<Vec<f64>>) {
        self.previous = q;
        self.sx.forget();
    }

    /// Per goal of the last solve: position error (m) or direction error (rad).
    pub fn residuals(&self) -> &[f64] {
        &self.residuals
    }
}

#[cfg(test)]
mod tests;
