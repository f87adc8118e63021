//! Projection to the nearest configuration free of self-collision: what a
//! safety guard needs, with no retargeting goals (a box-constrained LM on
//! every dof: the collision term plus a pull back towards the asked pose).
use crate::error::{Error, Result};
use crate::model::HandModel;
use crate::retarget::lm::{self, CollisionTerm, Sub, Workspace};
use crate::retarget::Problem;

use super::SelfCollision;

/// How [`SelfCollision::make_safe`] projects.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyOptions {
    /// Pairs closer than this (m) are pushed apart (a soft penalty).
    pub margin: f64,
    /// A result counts as free when no pair penetrates deeper than this (m).
    pub tolerance: f64,
    /// LM iterations per round (four rounds at rising collision weight).
    pub max_iterations: usize,
}

impl Default for SafetyOptions {
    /// Half a millimetre of margin and of tolerated penetration (the
    /// retargeter's collision defaults are these).
    fn default() -> Self {
        SafetyOptions {
            margin: 0.0005,
            tolerance: 0.0005,
            max_iterations: 100,
        }
    }
}

impl SafetyOptions {
    pub fn check(&self) -> Result<()> {
        for (n, v) in [("margin", self.margin), ("tolerance", self.tolerance)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Invalid(format!(
                    "make_safe: {n} must be finite and >= 0, got {v}"
                )));
            }
        }
        if self.max_iterations == 0 {
            return Err(Error::Invalid(
                "make_safe: max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// Per-thread scratch for [`SelfCollision::make_safe`].
#[derive(Debug, Clone)]
pub struct SafetyWorkspace {
    ws: Workspace,
    /// Every dof free, no goals.
    problem: Problem,
    vars: Vec<usize>,
    pairs: Vec<usize>,
    objects: Vec<usize>,
    x: Vec<f64>,
    reference: Vec<f64>,
}

impl SelfCollision {
    pub fn safety_workspace(&self, model: &HandModel) -> SafetyWorkspace {
        SafetyWorkspace {
            ws: Workspace::new(model, self),
            problem: Problem::new(model, Vec::new(), &vec![true; model.dof()], &[]),
            vars: (0..model.dof()).collect(),
            pairs: (0..self.pairs.len()).collect(),
            objects: (0..self.objects.len()).collect(),
            x: Vec::with_capacity(model.dof()),
            reference: Vec::with_capacity(model.dof()),
        }
    }

    /// Moves `q` (clamped into limits) to the nearest configuration free of
    /// self-collision; `false` if none was found (`q` is then the best
    /// attempt, still within limits). `opts` must have passed
    /// [`SafetyOptions::check`].
    pub fn make_safe(
        &self,
        model: &HandModel,
        q: &mut [f64],
        opts: &SafetyOptions,
        sw: &mut SafetyWorkspace,
    ) -> bool {
        let ws = &mut sw.ws;
        ws.q.copy_from_slice(q);
        model.clamp(&mut ws.q);
        let free = |ws: &mut Workspace| {
            self.min_distance_at(model, &ws.q, &mut ws.data, &mut ws.cws) >= -opts.tolerance
        };
        let mut ok = free(ws);
        if !ok {
            let p = &sw.problem;
            sw.reference.clear();
            sw.reference
                .extend(sw.vars.iter().map(|&v| ws.q[p.vars[v].dof]));
            sw.x.clone_from(&sw.reference);
            let mut weight = 1.0;
            for _ in 0..4 {
                let sub = Sub {
                    vars: &sw.vars,
                    goals: &[],
                    joints: None,
                    collision: Some(CollisionTerm {
                        sc: self,
                        pairs: &sw.pairs,
                        objects: &sw.objects,
                        margin: opts.margin,
                        weight,
                    }),
                    // 1 rad of joint motion weighs like 1 cm of penetration.
                    reg: Some((&sw.reference, 1e-4)),
                    cost_floor: 0.0,
                    stop_gain: lm::CONTACT_STOP_GAIN,
                };
                lm::solve(model, p, &[], &sub, &mut sw.x, opts.max_iterations, ws);
                ok = free(ws);
                if ok {
                    break;
                }
                weight *= 100.0;
            }
        }
        q.copy_from_slice(&ws.q);
        ok
    }
}
