//! Solves a [`Problem`]: each independent group (finger) alone, with warm
//! start and deterministic restarts, then a coupled solve with a collision
//! term for the groups that ended up in contact, then a final check.
use nalgebra::Vector3;

use super::lm::{self, CollisionTerm, LmResult, Sub, Workspace};
use super::problem::{group_bit, Problem};
use crate::collision::SelfCollision;
use crate::model::HandModel;

/// Solver settings (see `RetargetOptions` for their meaning).
#[derive(Debug, Clone, PartialEq)]
pub struct SolverSettings {
    pub max_iterations: usize,
    pub restarts: usize,
    /// Warm results whose RMS goal error exceeds this (m) also try restarts.
    pub restart_threshold: f64,
    pub collision: bool,
    pub collision_margin: f64,
    pub collision_weight: f64,
    pub penetration_tolerance: f64,
    /// Warm solves also pull towards the previous answer with this weight
    /// (per rad^2): near-ties between two minima then keep the old one.
    pub smoothness: f64,
}

/// What a solve did, for diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    pub cost: f64,
    pub iterations: usize,
    pub converged: bool,
    pub min_distance: f64,
    pub collision_free: bool,
    pub collision_solve: bool,
}

/// Extra scratch for the solver beyond the LM workspace.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    x: Vec<f64>,
    best: Vec<f64>,
    prev: Vec<f64>,
    vars: Vec<usize>,
    goals: Vec<usize>,
    joints: Vec<usize>,
    groups: Vec<bool>,
    /// Pairs the coupled solve watches.
    mask: Vec<usize>,
    /// Collision objects its variables move.
    objects: Vec<usize>,
    /// A rejected sticky solve: its groups and answer.
    alt_groups: Vec<bool>,
    alt_x: Vec<f64>,
    /// The stream's memory per group of problem `memo_for`: frames since
    /// restarts last searched its basins, and its cost on the last frame.
    memo_for: u64,
    memo_age: Vec<u32>,
    memo_cost: Vec<f64>,
    /// The pose the last final check ran at (empty: none) and its result:
    /// an answer that did not move keeps it (the check is a function of `q`).
    checked_q: Vec<f64>,
    checked_d: f64,
}

impl Scratch {
    /// Forget the per-group memory (the warm start was set from outside).
    pub fn forget(&mut self) {
        self.memo_for = 0;
        self.checked_q.clear();
    }
}

/// A warm answer far from goals it cannot reach (RMS above the restart
/// threshold, as human hands often are) is searched again with restarts
/// every this many frames, not every frame: along a smooth stream the
/// restarts keep finding the warm basin. Groups are staggered so that one
/// frame pays for one group's search at most.
const RECHECK: u32 = 8;
/// ...or at once, when its warm cost rose by more than this factor since
/// the last frame (a jump: the basin it tracks may be gone).
const JUMP: f64 = 1.5;

fn halton(mut i: usize, base: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

const PRIMES: [usize; 8] = [2, 3, 5, 7, 11, 13, 17, 19];

/// Seed `s` for the variables `vars`: 0 is mid-range, then a Halton sequence.
fn seed(p: &Problem, vars: &[usize], s: usize, x: &mut [f64]) {
    for (k, &v) in vars.iter().enumerate() {
        let (lo, hi) = (p.vars[v].lo, p.vars[v].hi);
        let u = if s == 0 {
            0.5
        } else {
            halton(s, PRIMES[k % PRIMES.len()])
        };
        x[k] = lo + u * (hi - lo);
    }
}

/// Cost at which goals are met to 0.01 micrometre RMS: LM stops there.
fn cost_floor(p: &Problem, goals: &[usize]) -> f64 {
    0.5 * goals.iter().map(|&g| p.goals[g].weight).sum::<f64>() * 1e-16
}

/// Relative gain at which a goal-only solve stops.
const GOAL_STOP_GAIN: f64 = 1e-8;
use lm::CONTACT_STOP_GAIN;

/// Pairs farther apart than this (m) stay out of a coupled solve.
const NEAR: f64 = 0.01;

pub struct Solver<'a> {
    pub model: &'a HandModel,
    pub sc: &'a SelfCollision,
    pub settings: &'a SolverSettings,
}

impl Solver<'_> {
    /// Solves from `ws.q` (fixed dofs set; variables hold the warm start when
    /// `warm`). The answer is left in `ws.q`, within limits.
    pub fn solve(
        &self,
        p: &Problem,
        targets: &[Vector3<f64>],
        warm: bool,
        ws: &mut Workspace,
        sx: &mut Scratch,
    ) -> Report {
        let (model, st) = (self.model, self.settings);
        model.clamp(&mut ws.q);
        // A warm start at the last answer finds `ws.data` still posed there.
        if ws.posed_at != ws.q {
            model.forward(&ws.q, &mut ws.data);
        }
        ws.posed_at.clear();
        let mut rep = Report {
            cost: 0.0,
            iterations: 0,
            converged: true,
            min_distance: f64::INFINITY,
            collision_free: true,
            collision_solve: false,
        };
        // Groups still in contact last frame start coupled, from the warm start.
        sx.groups.resize(p.groups.len(), false);
        if !(warm && st.collision) {
            sx.groups.iter_mut().for_each(|g| *g = false);
        }
        sx.alt_groups.clear();
        let ng = p.groups.len();
        if !warm || sx.memo_for != p.id || sx.memo_age.len() != ng {
            sx.memo_for = p.id;
            sx.memo_age.clear();
            sx.memo_age.resize(ng, u32::MAX);
            sx.memo_cost.clear();
            sx.memo_cost.resize(ng, f64::INFINITY);
        }
        let sticky = sx.groups.iter().any(|&g| g);
        // Whether `sx.groups` hold a coupled optimum at the base weight.
        let mut fresh = false;
        if sticky {
            rep.collision_solve = true;
            if let Some(r) = self.coupled(p, targets, st.collision_weight, ws, sx) {
                rep.iterations += r.iterations;
                let weight: f64 = sx.goals.iter().map(|&k| p.goals[k].weight).sum();
                if (2.0 * r.cost / weight.max(1e-12)).sqrt() > st.restart_threshold {
                    // Stuck far from the goals: solve these groups afresh below,
                    // keeping this answer should the same set need a re-solve.
                    sx.alt_groups.clone_from(&sx.groups);
                    sx.alt_x.clone_from(&sx.x);
                    sx.groups.iter_mut().for_each(|g| *g = false);
                } else {
                    rep.converged &= r.converged;
                    rep.cost += r.cost;
                    fresh = true;
                }
            }
        }
        for (gi, g) in p.groups.iter().enumerate() {
            if sx.groups[gi] {
                // Solved coupled: nothing to trust alone next frame.
                sx.memo_age[gi] = u32::MAX;
                continue;
            }
            let n = g.vars.len();
            sx.x.resize(n, 0.0);
            sx.best.resize(n, 0.0);
            let sub = Sub {
                vars: &g.vars,
                goals: &g.goals,
                joints: Some(&g.joints),
                collision: None,
                reg: None,
                cost_floor: cost_floor(p, &g.goals),
                stop_gain: GOAL_STOP_GAIN,
            };
            let weight: f64 = g.goals.iter().map(|&k| p.goals[k].weight).sum();
            let rms = |r: &LmResult| (2.0 * r.cost / weight.max(1e-12)).sqrt();
            let mut best: Option<LmResult> = None;
            if warm {
                for (k, &v) in g.vars.iter().enumerate() {
                    sx.x[k] = ws.q[p.vars[v].dof];
                }
                sx.prev.clear();
                sx.prev.extend_from_slice(&sx.x);
                let warm_sub = Sub {
                    vars: &g.vars,
                    goals: &g.goals,
                    joints: Some(&g.joints),
                    collision: None,
                    reg: (st.smoothness > 0.0).then_some((&sx.prev[..], st.smoothness)),
                    cost_floor: sub.cost_floor,
                    stop_gain: GOAL_STOP_GAIN,
                };
                // `ws.data` is posed at `ws.q` at each group's start (see below).
                ws.posed = true;
                let r = lm::solve(
                    model,
                    p,
                    targets,
                    &warm_sub,
                    &mut sx.x,
                    st.max_iterations,
                    ws,
                );
                rep.iterations += r.iterations;
                sx.best.copy_from_slice(&sx.x);
                best = Some(r);
            }
            let warm_cost = best.map(|r| r.cost);
            let far = best.is_none_or(|r| rms(&r) > st.restart_threshold);
            let trusted = warm_cost
                .is_some_and(|w| sx.memo_age[gi] < RECHECK && w <= JUMP * sx.memo_cost[gi]);
            // Whether `ws.data` may be posed elsewhere than at `sx.best`.
            let mut moved = !warm;
            if far && !trusted {
                moved = true;
                sx.memo_age[gi] = if warm {
                    0
                } else {
                    (gi * RECHECK as usize / ng.max(1)) as u32
                };
                let mut cold: Option<LmResult> = None;
                let mut hits = 0;
                for s in 0..=st.restarts {
                    seed(p, &g.vars, s, &mut sx.x);
                    if weight == st.collision_weight && sx.alt_groups == sx.groups {
                        // Same set as the rejected sticky solve: start from whichever is lower.
                        let here = lm::cost(model, p, targets, &sub, &sx.x, ws);
                        if lm::cost(model, p, targets, &sub, &sx.alt_x, ws) < here {
                            sx.x.clone_from(&sx.alt_x);
                        }
                        sx.alt_groups.clear();
                    }
                    let r = lm::solve(model, p, targets, &sub, &mut sx.x, st.max_iterations, ws);
                    rep.iterations += r.iterations;
                    let c = cold.map_or(f64::INFINITY, |b| b.cost);
                    if r.cost < c * (1.0 - 1e-6) - 1e-18 {
                        // Hysteresis: a warm answer is only replaced by a clearly better one.
                        if warm_cost.is_none_or(|w| r.cost < 0.5 * w) {
                            sx.best.copy_from_slice(&sx.x);
                            best = Some(r);
                        }
                        hits = 1;
                        cold = Some(r);
                    } else if r.cost <= c * (1.0 + 1e-6) + 1e-18 {
                        hits += 1;
                    }
                    // Stop once the minimum is exact or found from two seeds.
                    if rms(&r) < 1e-7 || hits >= 2 {
                        break;
                    }
                }
            } else {
                sx.memo_age[gi] = sx.memo_age[gi].saturating_add(1);
            }
            let b = best.unwrap_or_default();
            sx.memo_cost[gi] = b.cost;
            rep.cost += b.cost;
            rep.converged &= b.converged;
            p.apply(&g.vars, &sx.best, &mut ws.q);
            if moved {
                model.forward_joints(&g.joints, &ws.q, &mut ws.data);
            }
        }
        // `ws.data` is posed at `ws.q` here and after `separate` (each solve
        // ends evaluated at its answer): the check needs no FK of its own.
        self.verify_posed(ws, sx, &mut rep);
        if st.collision && rep.min_distance < 0.0 {
            self.separate(p, targets, fresh, ws, sx, &mut rep);
            self.verify_posed(ws, sx, &mut rep);
        }
        if rep.collision_solve && !self.in_contact(ws, sx) {
            sx.groups.iter_mut().for_each(|g| *g = false);
        }
        ws.posed_at.clone_from(&ws.q);
        rep
    }

    /// Final check of `ws.q`, with `ws.data` already posed at it.
    fn verify_posed(&self, ws: &mut Workspace, sx: &mut Scratch, rep: &mut Report) {
        let d = if sx.checked_q == ws.q {
            sx.checked_d
        } else {
            self.sc.pose(&ws.data, &mut ws.cws);
            sx.checked_q.clone_from(&ws.q);
            sx.checked_d = self.sc.min_distance(&mut ws.cws).0;
            sx.checked_d
        };
        rep.min_distance = d;
        rep.collision_free = d >= -self.settings.penetration_tolerance;
    }

    /// Coupled re-solve of the groups in contact, with the collision term at
    /// rising weights, growing the set (`sx.groups`) if new contacts appear.
    /// `fresh`: the set was just solved at the base weight (no re-solve).
    fn separate(
        &self,
        p: &Problem,
        targets: &[Vector3<f64>],
        fresh: bool,
        ws: &mut Workspace,
        sx: &mut Scratch,
        rep: &mut Report,
    ) {
        let (model, st, sc) = (self.model, self.settings, self.sc);
        let mut weight = st.collision_weight;
        for round in 0..4 {
            model.forward(&ws.q, &mut ws.data);
            sc.pose(&ws.data, &mut ws.cws);
            ws.pairs.clear();
            sc.distances(&ws.cws, 0.0, |_| true, &mut ws.pairs);
            let worst = ws
                .pairs
                .iter()
                .map(|d| d.sep.distance)
                .fold(f64::INFINITY, f64::min);
            if ws.pairs.is_empty() || (round > 0 && worst >= -st.penetration_tolerance) {
                return;
            }
            let mut grew = false;
            for k in 0..ws.pairs.len() {
                let (la, lb) = sc.pair_links(ws.pairs[k].pair);
                let touched = p.link_groups[la] | p.link_groups[lb];
                for (gi, g) in sx.groups.iter_mut().enumerate() {
                    if !*g && touched & group_bit(gi) != 0 {
                        *g = true;
                        grew = true;
                    }
                }
            }
            let covered = ws.pairs.iter().all(|d| sx.mask.contains(&d.pair));
            if !grew && round == 0 && fresh && covered {
                continue;
            }
            if !grew && round > 0 {
                weight *= 10.0;
            }
            rep.collision_solve = true;
            match self.coupled(p, targets, weight, ws, sx) {
                Some(r) => {
                    rep.iterations += r.iterations;
                    rep.converged &= r.converged;
                }
                None => return, // Contacts between links no variable moves.
            }
        }
    }

    /// One LM solve of the groups flagged in `sx.groups` together, with the
    /// collision term; `None` if no group is flagged.
    fn coupled(
        &self,
        p: &Problem,
        targets: &[Vector3<f64>],
        weight: f64,
        ws: &mut Workspace,
        sx: &mut Scratch,
    ) -> Option<LmResult> {
        let (model, st, sc) = (self.model, self.settings, self.sc);
        sx.vars.clear();
        sx.goals.clear();
        sx.joints.clear();
        let mut selected = 0u64;
        for (gi, g) in p.groups.iter().enumerate() {
            if sx.groups[gi] {
                sx.vars.extend(&g.vars);
                sx.goals.extend(&g.goals);
                sx.joints.extend(&g.joints);
                selected |= group_bit(gi);
            }
        }
        if sx.vars.is_empty() {
            return None;
        }
        // Joint indices are topologically sorted: sorted, the union stays valid FK order.
        sx.joints.sort_unstable();
        sx.joints.dedup();
        // Only pairs already near can touch within one warm solve; one that
        // does anyway shows in the final check and joins on the re-solve.
        sc.pose(&ws.data, &mut ws.cws);
        sx.objects.clear();
        sx.objects.extend(
            (0..sc.objects.len()).filter(|&o| p.link_groups[sc.objects[o].link] & selected != 0),
        );
        sx.mask.clear();
        for pair in 0..sc.pairs.len() {
            let (la, lb) = sc.pair_links(pair);
            if (p.link_groups[la] | p.link_groups[lb]) & selected != 0
                && sc.bound(pair, &ws.cws) < NEAR
            {
                sx.mask.push(pair);
            }
        }
        sx.x.clear();
        sx.x.extend(sx.vars.iter().map(|&v| ws.q[p.vars[v].dof]));
        let sub = Sub {
            vars: &sx.vars,
            goals: &sx.goals,
            joints: Some(&sx.joints),
            collision: Some(CollisionTerm {
                sc,
                pairs: &sx.mask,
                objects: &sx.objects,
                margin: st.collision_margin,
                weight,
            }),
            reg: None,
            cost_floor: cost_floor(p, &sx.goals),
            stop_gain: CONTACT_STOP_GAIN,
        };
        if weight == st.collision_weight && sx.alt_groups == sx.groups {
            // Same set as the rejected sticky solve: start from whichever is lower.
            let here = lm::cost(model, p, targets, &sub, &sx.x, ws);
            if lm::cost(model, p, targets, &sub, &sx.alt_x, ws) < here {
                sx.x.clone_from(&sx.alt_x);
            }
            sx.alt_groups.clear();
        }
        Some(lm::solve(
            model,
            p,
            targets,
            &sub,
            &mut sx.x,
            st.max_iterations,
            ws,
        ))
    }

    /// Whether any pair the last coupled solve watched is within the margin.
    fn in_contact(&self, ws: &mut Workspace, sx: &Scratch) -> bool {
        let sc = self.sc;
        sc.pose(&ws.data, &mut ws.cws);
        ws.pairs.clear();
        sc.distances_of(
            &ws.cws,
            self.settings.collision_margin,
            &sx.mask,
            &mut ws.pairs,
        );
        !ws.pairs.is_empty()
    }
}
