//! Forward kinematics and Jacobians over a [`HandModel`], using a reusable
//! [`Data`] workspace so that hot loops allocate nothing.
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::model::{HandModel, JointKind};

/// Per-configuration scratch state: one pose per link, in the root frame.
#[derive(Debug, Clone)]
pub struct Data {
    pub poses: Vec<Isometry3<f64>>,
}

impl Data {
    pub fn new(model: &HandModel) -> Self {
        Data {
            poses: vec![Isometry3::identity(); model.links.len()],
        }
    }
}

impl HandModel {
    /// Poses every link for configuration `q` (length `dof`, unchecked: call
    /// [`HandModel::check_q`] on untrusted input).
    pub fn forward(&self, q: &[f64], data: &mut Data) {
        debug_assert_eq!(q.len(), self.dof());
        data.poses[self.root] = Isometry3::identity();
        for j in 0..self.joints.len() {
            self.forward_joint(j, q, data);
        }
    }

    /// Re-poses only the child links of `joints` (topologically sorted), for
    /// solvers that move a few dofs while the rest of `data` stays valid.
    pub fn forward_joints(&self, joints: &[usize], q: &[f64], data: &mut Data) {
        for &j in joints {
            self.forward_joint(j, q, data);
        }
    }

    #[inline]
    fn forward_joint(&self, j: usize, q: &[f64], data: &mut Data) {
        let joint = &self.joints[j];
        let frame = data.poses[joint.parent] * joint.origin;
        data.poses[joint.child] = match joint.kind {
            JointKind::Fixed => frame,
            JointKind::Revolute => {
                let r = UnitQuaternion::from_axis_angle(&joint.axis, self.joint_value(j, q));
                Isometry3::from_parts(frame.translation, frame.rotation * r)
            }
            JointKind::Prismatic => {
                let t = joint.axis.into_inner() * self.joint_value(j, q);
                frame * Translation3::from(t)
            }
        };
    }

    /// World axis and origin of moving joint `j` after [`HandModel::forward`].
    #[inline]
    pub fn joint_axis_world(&self, j: usize, data: &Data) -> (Vector3<f64>, Vector3<f64>) {
        let joint = &self.joints[j];
        let pose = &data.poses[joint.child];
        let axis = pose.rotation * joint.axis.into_inner();
        let origin = match joint.kind {
            // The child frame is the joint frame rotated about the axis.
            JointKind::Revolute | JointKind::Fixed => pose.translation.vector,
            JointKind::Prismatic => {
                data.poses[joint.parent]
                    .transform_point(&Point3::from(joint.origin.translation.vector))
                    .coords
            }
        };
        (axis, origin)
    }

    /// Calls `f(dof, multiplier, joint_index)` for each degree of freedom that
    /// moves `link`, root first. Mimic joints report their source dof.
    #[inline]
    pub fn for_each_chain_dof(&self, link: usize, mut f: impl FnMut(usize, f64, usize)) {
        use crate::model::Drive;
        for &j in &self.chains[link] {
            match self.joints[j].drive {
                Drive::Dof(d) => f(d, 1.0, j),
                Drive::Mimic {
                    dof, multiplier, ..
                } => f(dof, multiplier, j),
                Drive::None => {}
            }
        }
    }

    /// Jacobian of world point `p`, rigidly attached to `link`, w.r.t. `q`.
    /// `out[d]` is d p / d q[d]; entries of dofs not on the chain are zeroed.
    pub fn point_jacobian(
        &self,
        data: &Data,
        link: usize,
        p: &Vector3<f64>,
        out: &mut [Vector3<f64>],
    ) {
        out.iter_mut().for_each(|c| *c = Vector3::zeros());
        self.for_each_chain_dof(link, |d, m, j| {
            let (axis, origin) = self.joint_axis_world(j, data);
            out[d] += m * match self.joints[j].kind {
                JointKind::Prismatic => axis,
                _ => axis.cross(&(p - origin)),
            };
        });
    }

    /// Angular-velocity Jacobian of `link`: `out[d]` is the rotation rate
    /// vector per unit of q[d]. A link-fixed direction `v` then has
    /// d v / d q[d] = out[d] x v.
    pub fn angular_jacobian(&self, data: &Data, link: usize, out: &mut [Vector3<f64>]) {
        out.iter_mut().for_each(|c| *c = Vector3::zeros());
        self.for_each_chain_dof(link, |d, m, j| {
            if self.joints[j].kind == JointKind::Revolute {
                out[d] += m * self.joint_axis_world(j, data).0;
            }
        });
    }
}

/// Where link positions or poses are expressed.
#[derive(Debug, Clone, Copy)]
pub enum Frame {
    Root,
    Link(usize),
}

impl HandModel {
    /// Pose of `link` in `frame` after [`HandModel::forward`].
    #[inline]
    pub fn pose_in(&self, data: &Data, link: usize, frame: Frame) -> Isometry3<f64> {
        match frame {
            Frame::Root => data.poses[link],
            Frame::Link(f) => data.poses[f].inv_mul(&data.poses[link]),
        }
    }

    /// Positions of `links` in `frame` for each row of `qs` (row-major,
    /// `dof` values per row), written to `out` (rows x links x 3). Runs in
    /// parallel over rows; rows must already be validated.
    pub fn link_positions_batch(&self, qs: &[f64], links: &[usize], frame: Frame, out: &mut [f64]) {
        use rayon::prelude::*;
        let dof = self.dof();
        let stride = links.len() * 3;
        if stride == 0 || dof == 0 {
            return;
        }
        // Chunks of rows amortise the workspace and the scheduling.
        const ROWS: usize = 256;
        out.par_chunks_mut(stride * ROWS)
            .zip(qs.par_chunks(dof * ROWS))
            .for_each_init(
                || Data::new(self),
                |data, (o, q)| {
                    for (orow, qrow) in o.chunks_mut(stride).zip(q.chunks(dof)) {
                        self.forward(qrow, data);
                        let inv = match frame {
                            Frame::Root => Isometry3::identity(),
                            Frame::Link(f) => data.poses[f].inverse(),
                        };
                        for (k, &l) in links.iter().enumerate() {
                            let p = inv * Point3::from(data.poses[l].translation.vector);
                            orow[3 * k..3 * k + 3].copy_from_slice(p.coords.as_slice());
                        }
                    }
                },
            );
    }

    /// Homogeneous 4x4 poses (row-major) of `links` in `frame` per row of `qs`.
    pub fn link_poses_batch(&self, qs: &[f64], links: &[usize], frame: Frame, out: &mut [f64]) {
        use rayon::prelude::*;
        let dof = self.dof();
        let stride = links.len() * 16;
        if stride == 0 || dof == 0 {
            return;
        }
        out.par_chunks_mut(stride)
            .zip(qs.par_chunks(dof))
            .for_each_init(
                || Data::new(self),
                |data, (orow, qrow)| {
                    self.forward(qrow, data);
                    for (k, &l) in links.iter().enumerate() {
                        let m = self.pose_in(data, l, frame).to_homogeneous();
                        for r in 0..4 {
                            for c in 0..4 {
                                orow[16 * k + 4 * r + c] = m[(r, c)];
                            }
                        }
                    }
                },
            );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn tip(model: &HandModel, data: &Data, name: &str) -> Vector3<f64> {
        data.poses[model.link_index(name).unwrap()]
            .translation
            .vector
    }

    #[test]
    fn zero_pose_matches_reference_table() {
        let m = HandModel::shadow_hand();
        assert_eq!(m.dof(), 24);
        let mut d = Data::new(&m);
        m.forward(&[0.0; 24], &mut d);
        let palm = d.poses[m.link_index("palm").unwrap()];
        let fftip = palm.inverse_transform_point(&Point3::from(tip(&m, &d, "fftip")));
        assert_relative_eq!(
            fftip.coords,
            Vector3::new(0.033, 0.0, 0.191),
            epsilon = 1e-9
        );
        // Palm sits 0.21301 + 0.034 above the forearm origin, 10 mm towards -y.
        assert_relative_eq!(
            palm.translation.vector,
            Vector3::new(0.0, -0.01, 0.24701),
            epsilon = 1e-9
        );
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let m = HandModel::shadow_hand();
        let mut d = Data::new(&m);
        let q: Vec<f64> = (0..24)
            .map(|i| 0.5 * (m.lower[i] + m.upper[i]) + 0.01 * i as f64)
            .collect();
        m.forward(&q, &mut d);
        let link = m.link_index("thtip").unwrap();
        let p = d.poses[link].translation.vector;
        let v = d.poses[link].rotation * Vector3::z();
        let mut jp = vec![Vector3::zeros(); 24];
        let mut jw = vec![Vector3::zeros(); 24];
        m.point_jacobian(&d, link, &p, &mut jp);
        m.angular_jacobian(&d, link, &mut jw);
        let h = 1e-6;
        for k in 0..24 {
            let mut qp = q.clone();
            qp[k] += h;
            let mut dp = Data::new(&m);
            m.forward(&qp, &mut dp);
            let fd = (dp.poses[link].translation.vector - p) / h;
            assert_relative_eq!(fd, jp[k], epsilon = 1e-5);
            let fdv = (dp.poses[link].rotation * Vector3::z() - v) / h;
            assert_relative_eq!(fdv, jw[k].cross(&v), epsilon = 1e-5);
        }
    }
}
