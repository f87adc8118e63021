//! TeachNet's mapping: BigHand keypoints (mm, camera frame) to robot goals
//! in the palm frame, keeping human segment directions with robot lengths.
use nalgebra::{Matrix3, Point3, Vector3};

use super::problem::{Goal, GoalKind};
use crate::error::{Error, Result};
use crate::kinematics::Data;
use crate::model::HandModel;
use crate::spec::{BIGHAND_NAMES, BIGHAND_OF_FINGER, BIGHAND_PALM, FINGERS, KEYPOINT_KINDS};

/// How the human palm frame is built from the keypoints (docs/mapping.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PalmFrame {
    /// The rotation that best aligns the human wrist and index, middle and
    /// ring MCPs with the robot's (least squares, Kabsch): a 44 mm baseline
    /// across the palm instead of 18 mm.
    Fit,
    /// The paper's: z to the middle of MMCP and RMCP, y normal to the plane
    /// of the wrist and those two points (only 18 mm apart: ill-conditioned).
    Paper,
}

/// Where a finger's chain of targets starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// At the robot's knuckle (projected onto its reachable circle when one
    /// joint moves it, e.g. the little finger's LFJ5).
    Knuckle,
    /// The paper's: human wrist->MCP direction at the robot's length.
    Wrist,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    pub tip: f64,
    pub pip: f64,
    pub dip: f64,
    /// Only where the MCP link can move (the little finger).
    pub mcp: f64,
    pub direction: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Knuckle {
    Fixed(Vector3<f64>),
    /// Rotation of `radial` about unit `axis` through `centre` by `[lo, hi]`.
    Circle {
        centre: Vector3<f64>,
        axis: Vector3<f64>,
        radial: Vector3<f64>,
        lo: f64,
        hi: f64,
    },
    Free,
}

#[derive(Debug, Clone, PartialEq)]
struct Finger {
    links: [usize; 4],
    knuckle: Knuckle,
    /// Robot lengths (m): wrist->MCP, MCP->PIP, PIP->DIP, DIP->TIP, PIP->TIP.
    len: [f64; 5],
}

/// Built once per model and options.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping {
    fingers: Vec<Finger>,
    pub goals: Vec<Goal>,
    pub names: Vec<String>,
    /// Per goal: (finger, what) to fill its target each frame.
    slots: Vec<(usize, Slot)>,
    anchor: Anchor,
    replace_lengths: bool,
    fixed_distal: bool,
    mirror: bool,
    frame: PalmFrame,
    /// The robot's wrist and FF/MF/RF knuckles (palm frame, m), centred.
    palm_ref: [Vector3<f64>; 4],
}

/// BigHand indices of the points the fitted palm frame aligns: those rigid
/// with the palm (the wrist and the index, middle and ring MCPs).
const PALM_POINTS: [usize; 4] = BIGHAND_PALM;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Tip,
    Pip,
    Dip,
    Mcp,
    ProximalDir,
    DistalDir,
}

pub struct MappingOptions {
    pub weights: Weights,
    pub anchor: Anchor,
    pub replace_lengths: bool,
    pub fixed_distal: bool,
    pub mirror: bool,
    pub frame: PalmFrame,
}

impl Mapping {
    /// `q_ref`: the robot's reference pose for lengths (zero pose, distal
    /// joints at their fixed angle); `palm` the frame of the targets.
    pub fn new(
        model: &HandModel,
        palm: usize,
        q_ref: &[f64],
        opts: &MappingOptions,
    ) -> Result<Self> {
        let mut data = Data::new(model);
        model.forward(q_ref, &mut data);
        let inv = data.poses[palm].inverse();
        let at = |l: usize| {
            inv.transform_point(&Point3::from(data.poses[l].translation.vector))
                .coords
        };
        let mut fingers = Vec::new();
        let (mut goals, mut names, mut slots) = (Vec::new(), Vec::new(), Vec::new());
        for (fi, f) in FINGERS.iter().enumerate() {
            let mut links = [0; 4];
            for (k, (_, kind)) in KEYPOINT_KINDS.iter().enumerate() {
                links[k] = model.link_index(&format!("{f}{kind}")).map_err(|_| {
                    Error::Invalid(format!(
                        "retargeting needs a Shadow hand: the model has no link '{f}{kind}'"
                    ))
                })?;
            }
            let p = links.map(at);
            let len = [
                p[0].norm(),
                (p[1] - p[0]).norm(),
                (p[2] - p[1]).norm(),
                (p[3] - p[2]).norm(),
                (p[3] - p[1]).norm(),
            ];
            if len[1..].iter().any(|&l| l < 1e-4) {
                return Err(Error::Invalid(format!(
                    "finger '{f}' has a zero-length segment"
                )));
            }
            let knuckle = knuckle_of(model, palm, links[0], q_ref, &data);
            let movable = !matches!(knuckle, Knuckle::Fixed(_));
            let mut add = |slot: Slot, link: usize, kind: GoalKind, w: f64, name: String| {
                if w > 0.0 {
                    goals.push(Goal {
                        link,
                        kind,
                        weight: w,
                    });
                    names.push(name);
                    slots.push((fi, slot));
                }
            };
            let w = &opts.weights;
            let dir = |scale: f64| GoalKind::Direction {
                axis: Vector3::z(),
                scale,
            };
            add(
                Slot::Tip,
                links[3],
                GoalKind::Position,
                w.tip,
                format!("{f}_tip"),
            );
            add(
                Slot::Pip,
                links[1],
                GoalKind::Position,
                w.pip,
                format!("{f}_pip"),
            );
            add(
                Slot::Dip,
                links[2],
                GoalKind::Position,
                w.dip,
                format!("{f}_dip"),
            );
            if movable {
                add(
                    Slot::Mcp,
                    links[0],
                    GoalKind::Position,
                    w.mcp,
                    format!("{f}_mcp"),
                );
            }
            let axis_ok = |a: usize, b: usize| {
                let local = data.poses[a]
                    .inverse_transform_point(&Point3::from(data.poses[b].translation.vector));
                local.coords.normalize().dot(&Vector3::z()) > 1.0 - 1e-9
            };
            if !axis_ok(links[0], links[1]) || (*f == "th" && !axis_ok(links[2], links[3])) {
                return Err(Error::Invalid(format!(
                    "finger '{f}': direction goals need each phalanx along its link's z axis"
                )));
            }
            add(
                Slot::ProximalDir,
                links[0],
                dir(len[1]),
                w.direction,
                format!("{f}_proximal_dir"),
            );
            if *f == "th" {
                add(
                    Slot::DistalDir,
                    links[2],
                    dir(len[3]),
                    w.direction,
                    format!("{f}_distal_dir"),
                );
            }
            fingers.push(Finger {
                links,
                knuckle,
                len,
            });
        }
        let mut palm_ref = [Vector3::zeros(); 4];
        for (k, f) in FINGERS[..3].iter().enumerate() {
            palm_ref[k + 1] = at(model.link_index(&format!("{f}proximal"))?);
        }
        let mean = palm_ref.iter().sum::<Vector3<f64>>() / 4.0;
        let palm_ref = palm_ref.map(|p| p - mean);
        Ok(Mapping {
            fingers,
            goals,
            names,
            slots,
            anchor: opts.anchor,
            replace_lengths: opts.replace_lengths,
            fixed_distal: opts.fixed_distal,
            mirror: opts.mirror,
            frame: opts.frame,
            palm_ref,
        })
    }

    /// The human keypoints (m) in this mapping's palm frame, wrist at the
    /// origin: what the targets are built from.
    pub fn palm_keypoints(&self, kp: &[[f64; 3]; 21]) -> [Vector3<f64>; 21] {
        match self.frame {
            PalmFrame::Paper => human_frame(kp, self.mirror),
            PalmFrame::Fit => fitted_frame(kp, self.mirror, &self.palm_ref),
        }
    }

    /// Goal targets (palm frame, m) for one frame of keypoints (mm), which
    /// must have passed [`check_keypoints`].
    pub fn targets(&self, kp: &[[f64; 3]; 21], out: &mut [Vector3<f64>]) {
        let h = self.palm_keypoints(kp);
        let unit = |a: &Vector3<f64>, b: &Vector3<f64>| (b - a).normalize();
        for (fi, f) in self.fingers.iter().enumerate() {
            let [mcp, pip, dip, tip] = BIGHAND_OF_FINGER[fi].map(|i| h[i]);
            let (a, p, d, t) = if self.replace_lengths {
                let a = match (self.anchor, f.knuckle) {
                    (Anchor::Knuckle, Knuckle::Fixed(k)) => k,
                    (Anchor::Knuckle, c @ Knuckle::Circle { .. }) => on_circle(&c, &mcp),
                    _ => mcp.normalize() * f.len[0],
                };
                let p = a + unit(&mcp, &pip) * f.len[1];
                let d = p + unit(&pip, &dip) * f.len[2];
                let t = if self.fixed_distal {
                    p + unit(&pip, &tip) * f.len[4]
                } else {
                    d + unit(&dip, &tip) * f.len[3]
                };
                (a, p, d, t)
            } else {
                (mcp, pip, dip, tip)
            };
            for (g, &(gf, slot)) in self.slots.iter().enumerate() {
                if gf != fi {
                    continue;
                }
                out[g] = match slot {
                    Slot::Tip => t,
                    Slot::Pip => p,
                    Slot::Dip => d,
                    Slot::Mcp => a,
                    Slot::ProximalDir => unit(&mcp, &pip),
                    Slot::DistalDir => unit(&dip, &tip),
                };
            }
        }
    }
}

/// How the MCP keypoint moves relative to the palm: not at all, on a
/// circle (one revolute dof), or otherwise.
fn knuckle_of(model: &HandModel, palm: usize, link: usize, q: &[f64], data: &Data) -> Knuckle {
    let inv = data.poses[palm].inverse();
    let at = |d: &Data| {
        inv.transform_point(&Point3::from(d.poses[link].translation.vector))
            .coords
    };
    let p0 = at(data);
    let palm_dofs: Vec<usize> = {
        let mut v = Vec::new();
        model.for_each_chain_dof(palm, |d, _, _| v.push(d));
        v
    };
    let mut moving = Vec::new();
    let mut probe = Data::new(model);
    model.for_each_chain_dof(link, |d, _, j| {
        if palm_dofs.contains(&d) {
            return;
        }
        let mut qp = q.to_vec();
        qp[d] += 0.1;
        model.forward(&qp, &mut probe);
        if (at(&probe) - p0).norm() > 1e-9 {
            moving.push((d, j));
        }
    });
    match moving.as_slice() {
        [] => Knuckle::Fixed(p0),
        &[(d, j)] if model.joints[j].kind == crate::model::JointKind::Revolute => {
            let (axis, origin) = model.joint_axis_world(j, data);
            let axis = inv.rotation * axis;
            let origin = inv.transform_point(&Point3::from(origin)).coords;
            let along = (p0 - origin).dot(&axis);
            let centre = origin + axis * along;
            Knuckle::Circle {
                centre,
                axis,
                radial: p0 - centre,
                lo: model.lower[d] - q[d],
                hi: model.upper[d] - q[d],
            }
        }
        _ => Knuckle::Free,
    }
}

/// The point of the knuckle's circle hit by the ray from the wrist through
/// the human MCP (nearest in angle when the ray misses the plane).
fn on_circle(c: &Knuckle, mcp: &Vector3<f64>) -> Vector3<f64> {
    let Knuckle::Circle {
        centre,
        axis,
        radial,
        lo,
        hi,
    } = *c
    else {
        return *mcp;
    };
    let u = mcp.normalize();
    let denom = u.dot(&axis);
    let x = if denom.abs() > 1e-6 {
        u * (centre.dot(&axis) / denom)
    } else {
        *mcp
    };
    let e1 = radial.normalize();
    let e2 = axis.cross(&e1);
    let v = x - centre;
    let theta = v.dot(&e2).atan2(v.dot(&e1)).clamp(lo, hi);
    centre + (e1 * theta.cos() + e2 * theta.sin()) * radial.norm()
}

/// Keypoints in metres, camera x mirrored for a left hand.
fn metres(kp: &[[f64; 3]; 21], mirror: bool) -> [Vector3<f64>; 21] {
    kp.map(|k| Vector3::new(if mirror { -k[0] } else { k[0] }, k[1], k[2]) * 1e-3)
}

/// The 21 keypoints in the paper's human wrist frame (docs/mapping.md), metres.
pub fn human_frame(kp: &[[f64; 3]; 21], mirror: bool) -> [Vector3<f64>; 21] {
    let p = metres(kp, mirror);
    let (m, r) = (p[3] - p[0], p[4] - p[0]);
    let z = (m + r).normalize();
    let y = r.cross(&m).normalize();
    let x = y.cross(&z);
    let rt = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    p.map(|v| rt * (v - p[0]))
}

/// The 21 keypoints, wrist at the origin, turned by the rotation that best
/// aligns the wrist and FF/MF/RF MCPs with `palm_ref` (centred robot points):
/// Kabsch, with the sign fixed so that the result is a proper rotation.
pub fn fitted_frame(
    kp: &[[f64; 3]; 21],
    mirror: bool,
    palm_ref: &[Vector3<f64>; 4],
) -> [Vector3<f64>; 21] {
    let p = metres(kp, mirror);
    let mean = PALM_POINTS.iter().map(|&i| p[i]).sum::<Vector3<f64>>() / 4.0;
    let mut h = Matrix3::zeros();
    for (k, &i) in PALM_POINTS.iter().enumerate() {
        h += (p[i] - mean) * palm_ref[k].transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (v_t.transpose() * u.transpose()).determinant().signum();
    let rt = v_t.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    p.map(|v| rt * (v - p[0]))
}

/// Rejects what the mapping cannot use, naming the problem.
pub fn check_keypoints(kp: &[[f64; 3]; 21]) -> Result<()> {
    for (i, k) in kp.iter().enumerate() {
        if let Some(c) = k.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("keypoint {i} ({})", BIGHAND_NAMES[i]),
                index: c,
            });
        }
    }
    let v = |i: usize| Vector3::from(kp[i]);
    let (m, r) = (v(3) - v(0), v(4) - v(0));
    let size = m.norm();
    if size < 1e-9 {
        return Err(Error::Invalid(
            "degenerate hand: the wrist and the middle MCP coincide".into(),
        ));
    }
    if !(30.0..=300.0).contains(&size) {
        let hint = if size < 30.0 {
            " (metres given where millimetres are expected?)"
        } else {
            ""
        };
        return Err(Error::Invalid(format!(
            "implausible scale: wrist to middle MCP is {size:.4}, expected 30-300 mm{hint}"
        )));
    }
    if r.norm() < 1.0 || r.cross(&m).norm() < (1f64.to_radians()).sin() * r.norm() * size {
        return Err(Error::Invalid(
            "degenerate hand: the wrist, middle MCP and ring MCP are collinear or coincident"
                .into(),
        ));
    }
    let mut bones: Vec<(usize, usize)> = (1..=5).map(|i| (0, i)).collect();
    for f in BIGHAND_OF_FINGER {
        bones.extend(f.windows(2).map(|w| (w[0], w[1])));
    }
    for (a, b) in bones {
        if (v(b) - v(a)).norm() < 1.0 {
            return Err(Error::Invalid(format!(
                "degenerate hand: zero-length bone {}-{} (keypoints {a}-{b})",
                BIGHAND_NAMES[a], BIGHAND_NAMES[b]
            )));
        }
    }
    Ok(())
}

/// The robot's own keypoints in BigHand order (mm, palm frame: the wrist
/// keypoint is the palm origin), from posed `data`. For tests and benchmarks.
pub fn robot_keypoints(model: &HandModel, palm: usize, data: &Data) -> Result<[[f64; 3]; 21]> {
    let inv = data.poses[palm].inverse();
    let mut out = [[0.0; 3]; 21];
    for (fi, f) in FINGERS.iter().enumerate() {
        for (k, (_, kind)) in KEYPOINT_KINDS.iter().enumerate() {
            let l = model.link_index(&format!("{f}{kind}"))?;
            let p = inv.transform_point(&Point3::from(data.poses[l].translation.vector)) * 1e3;
            out[BIGHAND_OF_FINGER[fi][k]] = [p.x, p.y, p.z];
        }
    }
    Ok(out)
}
