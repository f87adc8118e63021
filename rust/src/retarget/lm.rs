//! Box-constrained Levenberg-Marquardt over a subset of variables, with
//! analytic Jacobians and an active set for variables pinned at a bound.
use nalgebra::Vector3;

use super::problem::{GoalKind, Problem};
use crate::collision::{CollisionWorkspace, PairDistance, SelfCollision};
use crate::kinematics::Data;
use crate::model::HandModel;

/// Collision term `sqrt(weight) * max(0, margin - d)` for the listed pairs.
pub struct CollisionTerm<'a> {
    pub sc: &'a SelfCollision,
    pub pairs: &'a [usize],
    /// Objects re-posed at each evaluation (those the variables move); the
    /// rest must already be posed in the workspace.
    pub objects: &'a [usize],
    pub margin: f64,
    pub weight: f64,
}

/// One sub-problem: which variables move, which goals count.
pub struct Sub<'a> {
    pub vars: &'a [usize],
    pub goals: &'a [usize],
    /// Joints to re-pose; `None` re-poses everything.
    pub joints: Option<&'a [usize]>,
    pub collision: Option<CollisionTerm<'a>>,
    /// Pull towards `x_ref` with this weight (rad^-2), for `make_safe`.
    pub reg: Option<(&'a [f64], f64)>,
    /// Stop once the cost is below this (goals met to well under a micrometre).
    pub cost_floor: f64,
    /// Stop once an accepted step gains less than this fraction of the cost.
    pub stop_gain: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LmResult {
    pub cost: f64,
    pub iterations: usize,
    pub converged: bool,
}

/// Scratch for the solver; sized once, reused for every frame.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub q: Vec<f64>,
    pub data: Data,
    /// The `q` that `data` was left posed at by the last solve (empty when
    /// unknown): the next warm start from there skips its FK.
    pub posed_at: Vec<f64>,
    pub cws: CollisionWorkspace,
    pub pairs: Vec<PairDistance>,
    jp: Vec<Vector3<f64>>,
    jq: Vec<Vector3<f64>>,
    /// Per joint turned by the sub-problem: (variable slot, joint, axis * mult, origin).
    axes: Vec<(usize, usize, Vector3<f64>, Vector3<f64>)>,
    /// Per model joint: its entry in `axes`, or `usize::MAX`.
    axis_slot: Vec<usize>,
    r: Vec<f64>,
    jac: Vec<f64>,
    h: Vec<f64>,
    g: Vec<f64>,
    a: Vec<f64>,
    step: Vec<f64>,
    xt: Vec<f64>,
    /// Non-zeros of one Jacobian row.
    nz: Vec<(usize, f64)>,
    free: Vec<usize>,
    /// Set by a caller just before [`solve`]: `data` is posed at `q`.
    pub posed: bool,
}

impl Workspace {
    pub fn new(model: &HandModel, sc: &SelfCollision) -> Self {
        let n = model.dof();
        Workspace {
            q: vec![0.0; n],
            data: Data::new(model),
            posed_at: Vec::with_capacity(n),
            cws: sc.workspace(),
            pairs: Vec::with_capacity(sc.pairs.len()),
            jp: vec![Vector3::zeros(); n],
            jq: vec![Vector3::zeros(); n],
            axes: Vec::with_capacity(2 * n),
            axis_slot: vec![usize::MAX; model.joints.len()],
            r: Vec::with_capacity(256),
            jac: Vec::with_capacity(256 * n),
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            a: vec![0.0; n * n],
            step: vec![0.0; n],
            xt: vec![0.0; n],
            nz: Vec::with_capacity(n),
            free: Vec::with_capacity(n),
            posed: false,
        }
    }
}

/// Sum over the dofs a variable drives of `mult * cols[dof]`.
#[inline]
fn var_col(p: &Problem, v: usize, cols: &[Vector3<f64>]) -> Vector3<f64> {
    let var = &p.vars[v];
    let mut c = cols[var.dof];
    for &(d, r) in &var.tied {
        c += cols[d] * r;
    }
    c
}

/// Fills `ws.jp[k]` with d(point on `link`)/dx_k (or the angular rate if
/// `angular`) for each sub-problem variable slot `k`.
#[inline]
fn columns(
    model: &HandModel,
    n: usize,
    link: usize,
    pt: &Vector3<f64>,
    angular: bool,
    ws: &mut Workspace,
) {
    ws.jp[..n].iter_mut().for_each(|c| *c = Vector3::zeros());
    for &j in &model.chains[link] {
        let slot = ws.axis_slot[j];
        if slot != usize::MAX {
            let (k, _, axis, origin) = ws.axes[slot];
            ws.jp[k] += if angular {
                axis
            } else {
                axis.cross(&(pt - origin))
            };
        }
    }
}

/// Cost `0.5 |r|^2` at `x` (poses `ws` there; no Jacobian).
pub fn cost(
    model: &HandModel,
    p: &Problem,
    targets: &[Vector3<f64>],
    sub: &Sub,
    x: &[f64],
    ws: &mut Workspace,
) -> f64 {
    cost_at(model, p, targets, sub, x, false, ws)
}

/// Whether `q` already holds `x` for the sub-problem's variables (and the
/// dofs tied to them), so that applying `x` would change nothing.
fn holds(p: &Problem, vars: &[usize], x: &[f64], q: &[f64]) -> bool {
    vars.iter().zip(x).all(|(&v, &xk)| {
        let var = &p.vars[v];
        q[var.dof] == xk && var.tied.iter().all(|&(d, r)| q[d] == r * xk)
    })
}

/// Cost `0.5 |r|^2` at `x`, filling the residuals (and, with a collision
/// term, `ws.pairs`) but not the Jacobian. `posed`: the caller knows that
/// `ws.data` is posed at `ws.q`, so when `q` already holds `x` no FK runs.
fn cost_at(
    model: &HandModel,
    p: &Problem,
    targets: &[Vector3<f64>],
    sub: &Sub,
    x: &[f64],
    posed: bool,
    ws: &mut Workspace,
) -> f64 {
    if !(posed && holds(p, sub.vars, x, &ws.q)) {
        p.apply(sub.vars, x, &mut ws.q);
        match sub.joints {
            Some(js) => model.forward_joints(js, &ws.q, &mut ws.data),
            None => model.forward(&ws.q, &mut ws.data),
        }
    }
    ws.r.clear();
    for &gi in sub.goals {
        let goal = &p.goals[gi];
        let pose = ws.data.poses[goal.link];
        let sw = goal.weight.sqrt();
        let e = match goal.kind {
            GoalKind::Position => (pose.translation.vector - targets[gi]) * sw,
            GoalKind::Direction { axis, scale } => {
                (pose.rotation * axis - targets[gi]) * (sw * scale)
            }
        };
        ws.r.extend_from_slice(e.as_slice());
    }
    if let Some(c) = &sub.collision {
        c.sc.pose_objects(&ws.data, c.objects, &mut ws.cws);
        ws.pairs.clear();
        c.sc.distances_of(&ws.cws, c.margin, c.pairs, &mut ws.pairs);
        let sw = c.weight.sqrt();
        for pd in &ws.pairs {
            ws.r.push(sw * (c.margin - pd.sep.distance));
        }
    }
    if let Some((xr, w)) = sub.reg {
        let sw = w.sqrt();
        ws.r.extend(x.iter().zip(xr).map(|(a, b)| sw * (a - b)));
    }
    0.5 * ws.r.iter().map(|v| v * v).sum::<f64>()
}

/// The Jacobian (rows as [`cost_at`]'s residuals x n) at the point that
/// [`cost_at`] evaluated last (`ws.data` and `ws.pairs` posed there).
fn jacobian(model: &HandModel, p: &Problem, sub: &Sub, ws: &mut Workspace) {
    let n = sub.vars.len();
    ws.jac.clear();
    for &(_, j, _, _) in &ws.axes {
        ws.axis_slot[j] = usize::MAX;
    }
    ws.axes.clear();
    for (k, &v) in sub.vars.iter().enumerate() {
        for &(j, m) in &p.var_joints[v] {
            let (axis, origin) = model.joint_axis_world(j, &ws.data);
            ws.axis_slot[j] = ws.axes.len();
            ws.axes.push((k, j, axis * m, origin));
        }
    }
    for &gi in sub.goals {
        let goal = &p.goals[gi];
        let pose = ws.data.poses[goal.link];
        let sw = goal.weight.sqrt();
        let s = match goal.kind {
            GoalKind::Position => {
                let pt = pose.translation.vector;
                columns(model, n, goal.link, &pt, false, ws);
                sw
            }
            GoalKind::Direction { axis, scale } => {
                let dir = pose.rotation * axis;
                columns(model, n, goal.link, &dir, true, ws);
                for k in 0..n {
                    ws.jp[k] = ws.jp[k].cross(&dir);
                }
                sw * scale
            }
        };
        for row in 0..3 {
            for k in 0..n {
                ws.jac.push(s * ws.jp[k][row]);
            }
        }
    }
    if let Some(c) = &sub.collision {
        let sw = c.weight.sqrt();
        for k in 0..ws.pairs.len() {
            let pd = ws.pairs[k];
            let (la, lb) = c.sc.pair_links(pd.pair);
            model.point_jacobian(&ws.data, la, &pd.sep.point_a, &mut ws.jp);
            model.point_jacobian(&ws.data, lb, &pd.sep.point_b, &mut ws.jq);
            for &v in sub.vars {
                let dd = pd
                    .sep
                    .normal
                    .dot(&(var_col(p, v, &ws.jq) - var_col(p, v, &ws.jp)));
                ws.jac.push(-sw * dd);
            }
        }
    }
    if let Some((_, w)) = sub.reg {
        let sw = w.sqrt();
        for k in 0..n {
            for j in 0..n {
                ws.jac.push(if j == k { sw } else { 0.0 });
            }
        }
    }
}

/// `g = J^T r`, `h = J^T J`. In coupled solves goal rows only touch their
/// own finger's columns, so each row adds the outer product of its
/// non-zeros alone.
fn normal_equations(n: usize, ws: &mut Workspace) {
    if n == 0 {
        return;
    }
    if n <= 5 {
        // One finger: dense rows, the plain products are cheaper.
        let rows = ws.r.len();
        for i in 0..n {
            ws.g[i] = (0..rows).map(|r| ws.jac[r * n + i] * ws.r[r]).sum();
            for j in 0..=i {
                let h: f64 = (0..rows)
                    .map(|r| ws.jac[r * n + i] * ws.jac[r * n + j])
                    .sum();
                ws.h[i * n + j] = h;
                ws.h[j * n + i] = h;
            }
        }
        return;
    }
    ws.g[..n].iter_mut().for_each(|v| *v = 0.0);
    ws.h[..n * n].iter_mut().for_each(|v| *v = 0.0);
    for (row, &r) in ws.jac.chunks_exact(n).zip(&ws.r) {
        ws.nz.clear();
        ws.nz.extend(
            row.iter()
                .enumerate()
                .filter(|(_, v)| **v != 0.0)
                .map(|(k, &v)| (k, v)),
        );
        for (a, &(i, vi)) in ws.nz.iter().enumerate() {
            ws.g[i] += vi * r;
            for &(j, vj) in &ws.nz[..=a] {
                ws.h[i * n + j] += vi * vj;
            }
        }
    }
    for i in 0..n {
        for j in 0..i {
            ws.h[j * n + i] = ws.h[i * n + j];
        }
    }
}

/// In-place Cholesky solve of the SPD `a` (n x n, row-major) `x = a^-1 b`.
fn cholesky_solve(a: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

/// Solves with a collision term (coupled solves, `make_safe`): goals pushed
/// against a contact converge only linearly. Stopping at 1e-4 left the
/// benchmark's fingertip errors unchanged to 1 um (1e-3 did not); the final
/// check, not this stop, guards the penetration.
pub const CONTACT_STOP_GAIN: f64 = 1e-4;

/// Largest change of any variable in one iteration (rad).
const MAX_STEP: f64 = 0.25;

/// Minimises from `x` (in/out, clamped into bounds). On return the
/// workspace's `q`/`data` hold the returned `x`. A caller that knows
/// `ws.data` to be posed at `ws.q` says so with `ws.posed` (read once, then
/// cleared): a start that `q` already holds then skips its FK.
pub fn solve(
    model: &HandModel,
    p: &Problem,
    targets: &[Vector3<f64>],
    sub: &Sub,
    x: &mut [f64],
    max_iterations: usize,
    ws: &mut Workspace,
) -> LmResult {
    let n = sub.vars.len();
    for (k, &v) in sub.vars.iter().enumerate() {
        x[k] = x[k].clamp(p.vars[v].lo, p.vars[v].hi);
    }
    let posed = std::mem::take(&mut ws.posed);
    let mut cost = cost_at(model, p, targets, sub, x, posed, ws);
    let mut lambda = 1e-3;
    let mut res = LmResult {
        cost,
        iterations: 0,
        converged: cost < sub.cost_floor,
    };
    let mut at_x = true;
    while res.iterations < max_iterations && !res.converged {
        // `ws.data` is posed at `x` here: the start, or the step just taken.
        jacobian(model, p, sub, ws);
        res.iterations += 1;
        normal_equations(n, ws);
        // Active set: a variable at a bound whose gradient pushes it out stays put.
        ws.free.clear();
        for (k, &v) in sub.vars.iter().enumerate() {
            let var = &p.vars[v];
            let pinned = (x[k] <= var.lo && ws.g[k] > 0.0) || (x[k] >= var.hi && ws.g[k] < 0.0);
            if !pinned {
                ws.free.push(k);
            }
        }
        let gmax = ws.free.iter().map(|&k| ws.g[k].abs()).fold(0.0, f64::max);
        if gmax < 1e-15 {
            res.converged = true;
            break;
        }
        loop {
            let m = ws.free.len();
            for (i, &fi) in ws.free.iter().enumerate() {
                for (j, &fj) in ws.free.iter().enumerate() {
                    ws.a[i * m + j] = ws.h[fi * n + fj];
                }
                ws.a[i * m + i] += lambda * ws.h[fi * n + fi].max(1e-9);
                ws.step[i] = -ws.g[fi];
            }
            let ok = cholesky_solve(&mut ws.a[..m * m], m, &mut ws.step[..m]);
            // A capped step cannot leap over a ridge into another basin.
            let big = ws.step[..m].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if big > MAX_STEP {
                ws.step[..m].iter_mut().for_each(|v| *v *= MAX_STEP / big);
            }
            ws.xt[..n].copy_from_slice(&x[..n]);
            if ok {
                for (i, &fi) in ws.free.iter().enumerate() {
                    let var = &p.vars[sub.vars[fi]];
                    ws.xt[fi] = (x[fi] + ws.step[i]).clamp(var.lo, var.hi);
                }
            }
            let xt = std::mem::take(&mut ws.xt);
            let trial = if ok {
                cost_at(model, p, targets, sub, &xt[..n], false, ws)
            } else {
                f64::INFINITY
            };
            at_x = false;
            if trial < cost {
                let dx = (0..n).map(|k| (xt[k] - x[k]).abs()).fold(0.0, f64::max);
                let gain = cost - trial;
                x[..n].copy_from_slice(&xt[..n]);
                ws.xt = xt;
                at_x = true;
                cost = trial;
                lambda = (lambda * 0.3).max(1e-12);
                res.converged = dx < 1e-9 || gain <= sub.stop_gain * cost || cost < sub.cost_floor;
                break;
            }
            ws.xt = xt;
            lambda *= 6.0;
            if lambda > 1e8 {
                // No descent direction left: a (constrained) stationary point.
                res.converged = true;
                break;
            }
        }
    }
    if !at_x {
        cost = cost_at(model, p, targets, sub, x, false, ws);
    }
    res.cost = cost;
    res
}
