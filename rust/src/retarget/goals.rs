//! Robot-frame goals compiled once ([`GoalSet`]): links resolved, weights
//! checked and the problem built, so that a stream passes only its targets
//! each frame (one (n, 3) array) and nothing is validated twice.
use nalgebra::Vector3;

use super::problem::{Goal, GoalKind, Problem};
use super::{Diagnostics, Engine, State};
use crate::error::{Error, Result};
use crate::model::HandModel;

/// One goal as asked for: a link's origin at a point, or its z axis along a
/// direction, with a weight on the squared error.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalSpec {
    pub link: String,
    pub direction: bool,
    pub weight: f64,
}

/// Goals compiled for one [`Engine`] (its held and coupled joints).
#[derive(Debug, Clone)]
pub struct GoalSet {
    problem: Problem,
    names: Vec<String>,
    engine: u64,
}

impl GoalSet {
    /// Per goal: the link name, with `_dir` for a direction goal.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    pub fn problem(&self) -> &Problem {
        &self.problem
    }
}

/// A link's "length" for direction goals: its farthest child joint origin
/// (0.05 m for a link without one), so that a direction error weighs like
/// a position error at the far end of the link.
pub fn link_length(model: &HandModel, link: usize) -> f64 {
    let l = model
        .joints
        .iter()
        .filter(|j| j.parent == link)
        .map(|j| j.origin.translation.vector.norm())
        .fold(0.0, f64::max);
    if l > 1e-3 {
        l
    } else {
        0.05
    }
}

impl Engine {
    /// Compiles `specs` (at least one) into a goal set for this engine.
    pub fn goal_set(&self, specs: &[GoalSpec]) -> Result<GoalSet> {
        if specs.is_empty() {
            return Err(Error::Invalid("goals: expected at least one goal".into()));
        }
        let m = &*self.model;
        let mut goals = Vec::with_capacity(specs.len());
        let mut names = Vec::with_capacity(specs.len());
        for (i, s) in specs.iter().enumerate() {
            let link = m.link_index(&s.link)?;
            if !(s.weight.is_finite() && s.weight > 0.0) {
                return Err(Error::Invalid(format!(
                    "weight of goal {i} ({}) must be positive, got {}",
                    s.link, s.weight
                )));
            }
            let kind = if s.direction {
                GoalKind::Direction {
                    axis: Vector3::z(),
                    scale: link_length(m, link),
                }
            } else {
                GoalKind::Position
            };
            goals.push(Goal {
                link,
                kind,
                weight: s.weight,
            });
            names.push(if s.direction {
                format!("{}_dir", s.link)
            } else {
                s.link.clone()
            });
        }
        Ok(GoalSet {
            problem: self.problem_for(goals),
            names,
            engine: self.id,
        })
    }

    /// Solves `set` (from this engine) for `targets`, 3 values per goal:
    /// points (m) or directions (any nonzero length), in the palm frame or
    /// the root frame if `root_frame`.
    pub fn solve_set(
        &self,
        set: &GoalSet,
        targets: &[f64],
        root_frame: bool,
        st: &mut State,
        q: &mut [f64],
    ) -> Result<Diagnostics> {
        if set.engine != self.id {
            return Err(Error::Invalid(
                "goals: compiled by another Retargeter (other options or hand)".into(),
            ));
        }
        let n = set.len();
        if targets.len() != 3 * n {
            return Err(Error::Invalid(format!(
                "targets: {n} goals need shape ({n}, 3), got {} values",
                targets.len()
            )));
        }
        let mut world = std::mem::take(&mut st.custom);
        world.clear();
        for (i, g) in set.problem.goals.iter().enumerate() {
            let t = &targets[3 * i..3 * i + 3];
            if let Some(c) = t.iter().position(|v| !v.is_finite()) {
                st.custom = world;
                return Err(Error::NonFinite {
                    what: format!("target of goal {i} ({})", set.names[i]),
                    index: c,
                });
            }
            let v = Vector3::new(t[0], t[1], t[2]);
            world.push(match g.kind {
                GoalKind::Position => v,
                GoalKind::Direction { .. } => {
                    let len = v.norm();
                    if len < 1e-9 {
                        st.custom = world;
                        return Err(Error::Invalid(format!(
                            "direction of goal {i} ({}) is zero",
                            set.names[i]
                        )));
                    }
                    v / len
                }
            });
        }
        if !root_frame {
            self.palm_to_root(&set.problem, &mut world);
        }
        let d = self.run(&set.problem, &world, st, q);
        st.custom = world;
        Ok(d)
    }
}
