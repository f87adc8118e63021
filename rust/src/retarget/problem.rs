//! The structure of one retargeting problem: goals, which dofs are free,
//! tied (coupled distal joints) or fixed, and the independent groups of
//! variables (one per finger when the wrist is fixed).
use nalgebra::Vector3;

use crate::model::HandModel;

/// What a goal asks of its link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GoalKind {
    /// The link origin at a target point.
    Position,
    /// The link-fixed unit `axis` (link frame) along a target direction; the
    /// error is scaled by `scale` metres so it weighs like a position error
    /// at the far end of a `scale`-long segment.
    Direction { axis: Vector3<f64>, scale: f64 },
}

/// One goal: `weight` multiplies the squared error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    pub link: usize,
    pub kind: GoalKind,
    pub weight: f64,
}

/// A solver variable: one independent dof, plus the dofs tied to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Var {
    pub dof: usize,
    pub lo: f64,
    pub hi: f64,
    /// Other dofs driven as `ratio * x` (coupled distal joints).
    pub tied: Vec<(usize, f64)>,
}

/// A set of variables with the goals they alone move.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Group {
    pub vars: Vec<usize>,
    pub goals: Vec<usize>,
    /// Joints to re-pose when these variables change (topological order).
    pub joints: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub goals: Vec<Goal>,
    pub vars: Vec<Var>,
    /// `dof_var[d] = Some((v, m))`: dof `d` moves by `m` per unit of variable `v`.
    pub dof_var: Vec<Option<(usize, f64)>>,
    pub groups: Vec<Group>,
    /// Per variable: the joints it turns and by how much per unit.
    pub var_joints: Vec<Vec<(usize, f64)>>,
    /// Per link: bit [`group_bit`] of each group whose variables move it.
    pub link_groups: Vec<u64>,
    /// Unique per built problem: what the solver's per-group memory of a
    /// stream belongs to.
    pub id: u64,
}

static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

/// A group's bit in [`Problem::link_groups`]; groups past 63 share the last
/// bit (a superset: never misses a link).
#[inline]
pub fn group_bit(group: usize) -> u64 {
    1 << group.min(63)
}

impl Problem {
    /// `free[d]`: dof `d` is a variable; `ties`: (dof, source dof, ratio).
    pub fn new(
        model: &HandModel,
        goals: Vec<Goal>,
        free: &[bool],
        ties: &[(usize, usize, f64)],
    ) -> Self {
        let mut vars: Vec<Var> = Vec::new();
        let mut dof_var = vec![None; model.dof()];
        for d in 0..model.dof() {
            if free[d] {
                dof_var[d] = Some((vars.len(), 1.0));
                vars.push(Var {
                    dof: d,
                    lo: model.lower[d],
                    hi: model.upper[d],
                    tied: Vec::new(),
                });
            }
        }
        for &(d, src, ratio) in ties {
            if let Some((v, _)) = dof_var[src] {
                vars[v].tied.push((d, ratio));
                dof_var[d] = Some((v, ratio));
                // The tied dof's limits bound the source too.
                let (lo, hi) = (model.lower[d] / ratio, model.upper[d] / ratio);
                let (lo, hi) = if ratio > 0.0 { (lo, hi) } else { (hi, lo) };
                vars[v].lo = vars[v].lo.max(lo);
                vars[v].hi = vars[v].hi.min(hi);
            }
        }
        let var_joints = vars
            .iter()
            .map(|v| {
                let mut js = Vec::new();
                for (j, joint) in model.joints.iter().enumerate() {
                    if let crate::model::Drive::Dof(d) | crate::model::Drive::Mimic { dof: d, .. } =
                        joint.drive
                    {
                        let m = match joint.drive {
                            crate::model::Drive::Mimic { multiplier, .. } => multiplier,
                            _ => 1.0,
                        };
                        if d == v.dof {
                            js.push((j, m));
                        }
                        if let Some(&(_, r)) = v.tied.iter().find(|(t, _)| *t == d) {
                            js.push((j, m * r));
                        }
                    }
                }
                js
            })
            .collect();
        let mut p = Problem {
            goals,
            vars,
            dof_var,
            groups: Vec::new(),
            var_joints,
            link_groups: vec![0; model.links.len()],
            id: NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        };
        p.groups = p.split(model);
        let mut vs = Vec::new();
        for l in 0..model.links.len() {
            vs.clear();
            p.link_vars(model, l, &mut vs);
            for (gi, g) in p.groups.iter().enumerate() {
                if vs.iter().any(|v| g.vars.contains(v)) {
                    p.link_groups[l] |= group_bit(gi);
                }
            }
        }
        p
    }

    /// Variables moving `link` (through its chain), deduplicated.
    pub fn link_vars(&self, model: &HandModel, link: usize, out: &mut Vec<usize>) {
        model.for_each_chain_dof(link, |d, _, _| {
            if let Some((v, _)) = self.dof_var[d] {
                if !out.contains(&v) {
                    out.push(v);
                }
            }
        });
    }

    /// Union-find of variables that share a goal.
    fn split(&self, model: &HandModel) -> Vec<Group> {
        let n = self.vars.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        let mut vs = Vec::new();
        for g in &self.goals {
            vs.clear();
            self.link_vars(model, g.link, &mut vs);
            for w in vs.windows(2) {
                let (a, b) = (root(&mut parent, w[0]), root(&mut parent, w[1]));
                parent[a] = b;
            }
        }
        let mut groups: Vec<(usize, Group)> = Vec::new();
        for v in 0..n {
            let r = root(&mut parent, v);
            match groups.iter_mut().find(|(k, _)| *k == r) {
                Some((_, g)) => g.vars.push(v),
                None => groups.push((
                    r,
                    Group {
                        vars: vec![v],
                        ..Default::default()
                    },
                )),
            }
        }
        let mut out: Vec<Group> = groups.into_iter().map(|(_, g)| g).collect();
        for (gi, goal) in self.goals.iter().enumerate() {
            vs.clear();
            self.link_vars(model, goal.link, &mut vs);
            if let Some(&v) = vs.first() {
                if let Some(g) = out.iter_mut().find(|g| g.vars.contains(&v)) {
                    g.goals.push(gi);
                }
            }
        }
        // Variables no goal moves stay where they are: drop them.
        out.retain(|g| !g.goals.is_empty());
        for g in &mut out {
            g.joints = self.joints_moved_by(model, &g.vars);
        }
        out
    }

    /// Joints whose child pose depends on any of `vars`, in model order.
    pub fn joints_moved_by(&self, model: &HandModel, vars: &[usize]) -> Vec<usize> {
        (0..model.joints.len())
            .filter(|&j| {
                let mut hit = false;
                model.for_each_chain_dof(model.joints[j].child, |d, _, _| {
                    hit |= self.dof_var[d].is_some_and(|(v, _)| vars.contains(&v));
                });
                hit
            })
            .collect()
    }

    /// Writes variable values into the configuration (tied dofs included).
    #[inline]
    pub fn apply(&self, vars: &[usize], x: &[f64], q: &mut [f64]) {
        for (k, &v) in vars.iter().enumerate() {
            let var = &self.vars[v];
            q[var.dof] = x[k];
            for &(d, r) in &var.tied {
                q[d] = r * x[k];
            }
        }
    }
}
