//! Pinhole cameras, OpenCV conventions: camera x right, y down, z forward
//! (the optical axis); pixel `(row v, column u)` has its centre at image
//! coordinates `(u, v)`, so `u = cx + fx * x / z`, `v = cy + fy * y / z`.
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{Error, Result};
use crate::limits::MAX_COORD;

/// Largest accepted image side, in pixels.
pub const MAX_SIDE: usize = 8192;
/// Accepted focal lengths (pixels): beyond them rays degenerate in f32
/// (fx = 1e-300 rendered all-NaN depth).
pub const FOCAL_RANGE: (f64, f64) = (1e-3, 1e8);
/// Largest accepted principal point offset |cx|, |cy| (pixels).
pub const MAX_PRINCIPAL: f64 = 1e8;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
}

impl Intrinsics {
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: usize, height: usize) -> Result<Self> {
        let (lo, hi) = FOCAL_RANGE;
        for (name, v) in [("fx", fx), ("fy", fy)] {
            if !(v >= lo && v <= hi) {
                return Err(Error::Invalid(format!(
                    "camera {name} must be between {lo:e} and {hi:e} pixels, got {v:?}"
                )));
            }
        }
        for (name, v) in [("cx", cx), ("cy", cy)] {
            if v.is_nan() || v.abs() > MAX_PRINCIPAL {
                return Err(Error::Invalid(format!(
                    "camera {name} must be finite with |{name}| <= {MAX_PRINCIPAL:e} pixels, got {v:?}"
                )));
            }
        }
        for (name, v) in [("width", width), ("height", height)] {
            if v == 0 || v > MAX_SIDE {
                return Err(Error::Invalid(format!(
                    "camera {name} must be between 1 and {MAX_SIDE} pixels, got {v}"
                )));
            }
        }
        Ok(Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        })
    }

    /// TeachNet's simulated depth camera (docs/reference.md section 3): 640x480, hfov 1.0472 rad.
    /// The same numbers as `assets/cameras/teachnet.json` (a test checks).
    pub fn teachnet() -> Self {
        Intrinsics {
            fx: 554.255,
            fy: 554.255,
            cx: 320.5,
            cy: 240.5,
            width: 640,
            height: 480,
        }
    }

    /// TeachNet's near and far clip distances (m).
    pub const TEACHNET_CLIP: (f64, f64) = (0.05, 3.0);

    pub fn pixels(&self) -> usize {
        self.width * self.height
    }
}

/// A camera: intrinsics, pose (camera-to-root, OpenCV axes) and clip planes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    /// Camera frame in the root frame.
    pub pose: Isometry3<f64>,
    /// Clip planes as z-depths along the optical axis, metres.
    pub near: f64,
    pub far: f64,
}

/// Rotation from a Gazebo camera link (looks along +x, z up) to the OpenCV
/// optical frame: its columns are the optical x, y, z axes in link coordinates.
fn gazebo_to_optical() -> UnitQuaternion<f64> {
    let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

impl Camera {
    pub fn new(intrinsics: Intrinsics, pose: Isometry3<f64>, near: f64, far: f64) -> Result<Self> {
        let t = pose.translation.vector;
        let q = pose.rotation.coords;
        if !t.iter().chain(q.iter()).all(|v| v.is_finite()) {
            return Err(Error::Invalid(
                "camera pose contains a non-finite value (NaN or inf)".into(),
            ));
        }
        crate::limits::check_coords("camera position", t.as_slice())?;
        if !(near > 0.0 && near < far && far <= MAX_COORD) {
            return Err(Error::Invalid(format!(
                "camera clip planes need 0 < near < far <= {MAX_COORD:e} m, got near={near}, far={far}"
            )));
        }
        Ok(Camera {
            intrinsics,
            pose,
            near,
            far,
        })
    }

    /// From a Gazebo-style pose: camera link at `xyz` with fixed-axis
    /// roll-pitch-yaw `rpy` in the root frame, looking along the link's +x.
    pub fn from_gazebo(
        xyz: [f64; 3],
        rpy: [f64; 3],
        intrinsics: Intrinsics,
        near: f64,
        far: f64,
    ) -> Result<Self> {
        crate::error::check_finite("camera xyz", &xyz)?;
        crate::error::check_finite("camera rpy", &rpy)?;
        let link = Isometry3::from_parts(
            Translation3::new(xyz[0], xyz[1], xyz[2]),
            UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        );
        Self::new(intrinsics, link * gazebo_to_optical(), near, far)
    }

    /// From OpenCV extrinsics: `x_cam = R x_root + t`.
    pub fn from_opencv(
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        intrinsics: Intrinsics,
        near: f64,
        far: f64,
    ) -> Result<Self> {
        let rot = rotation_from_matrix(r, "R")?;
        crate::error::check_finite("t", t.as_slice())?;
        let world_to_cam = Isometry3::from_parts(Translation3::from(*t), rot);
        Self::new(intrinsics, world_to_cam.inverse(), near, far)
    }

    /// Camera-frame coordinates of a root-frame point.
    pub fn to_camera(&self, p: &Point3<f64>) -> Point3<f64> {
        self.pose.inverse_transform_point(p)
    }

    /// Image coordinates `(u, v)` and z-depth of a root-frame point; `None`
    /// for points with no image: at or behind the camera plane (z <= 0), or
    /// so close to it that u or v overflow.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.to_camera(p);
        if c.z <= 0.0 {
            return None;
        }
        let k = &self.intrinsics;
        let (u, v) = (k.cx + k.fx * c.x / c.z, k.cy + k.fy * c.y / c.z);
        (u.is_finite() && v.is_finite()).then_some((u, v, c.z))
    }

    /// Root-frame point seen at image coordinates `(u, v)` with z-depth `z`.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let k = &self.intrinsics;
        let c = Point3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z);
        self.pose.transform_point(&c)
    }

    /// The virtual camera that renders a hand-centred DeepPrior++ crop directly.
    ///
    /// Same centre of projection and rotation; the `size` x `size` image
    /// covers exactly the window `u +- (cube/2) fx/z`, `v +- (cube/2) fy/z`
    /// around the projection of `center` (root frame) at its depth `z`, with
    /// crop pixel `k` centred at window coordinate `(k + 0.5) / size` (the
    /// pixel-area convention of a resize).
    pub fn crop(&self, center: &Point3<f64>, cube: f64, size: usize) -> Result<Camera> {
        crate::error::check_finite("crop centre", center.coords.as_slice())?;
        if !(cube.is_finite() && cube > 0.0) {
            return Err(Error::Invalid(format!(
                "crop cube must be positive and finite, got {cube}"
            )));
        }
        let c = self.to_camera(center);
        if c.z <= self.near {
            return Err(Error::Invalid(format!(
                "crop centre is at depth {:.4} m, not in front of the camera (near plane {} m)",
                c.z, self.near
            )));
        }
        let s = size as f64;
        // Derived from fx' = fx * size / (cube fx / z), cx' = size (cx - u0) / window - 0.5.
        let f = s * c.z / cube;
        let cx = s / 2.0 - s * c.x / cube - 0.5;
        let cy = s / 2.0 - s * c.y / cube - 0.5;
        let k = Intrinsics::new(f, f, cx, cy, size, size)?;
        Camera::new(k, self.pose, self.near, self.far)
    }
}

/// A proper rotation from a 3x3 matrix, or an error naming `what`.
pub fn rotation_from_matrix(r: &Matrix3<f64>, what: &str) -> Result<UnitQuaternion<f64>> {
    crate::error::check_finite(what, r.as_slice())?;
    let orth = (r.transpose() * r - Matrix3::identity()).abs().max();
    if orth > 1e-6 || r.determinant() < 0.0 {
        return Err(Error::Invalid(format!(
            "{what} is not a rotation matrix (|R^T R - I| = {orth:.2e}, det = {:.4})",
            r.determinant()
        )));
    }
    Ok(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(*r),
    ))
}

#[cfg(test)]
mod tests {

    #[test]
    fn teachnet_intrinsics_are_the_camera_file_s() {
        let (t, (near, far)) = (Intrinsics::teachnet(), Intrinsics::TEACHNET_CLIP);
        let json = crate::render::TEACHNET_VIEWS_JSON.replace(' ', "");
        for (key, v) in [("fx", t.fx), ("fy", t.fy), ("cx", t.cx), ("cy", t.cy)] {
            assert!(json.contains(&format!("\"{key}\":{v}")), "{key}");
        }
        assert!(json.contains(&format!("\"width\":{},\"height\":{}", t.width, t.height)));
        assert!(json.contains(&format!("\"near\":{near},")));
        assert!(json.contains(&format!("\"far\":{far:.1},")));
    }

    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn gazebo_frontal_view_looks_along_plus_y() {
        let cam = Camera::from_gazebo(
            [0.0, -0.5, 0.35],
            [0.0, 0.0, std::f64::consts::FRAC_PI_2],
            Intrinsics::teachnet(),
            0.05,
            3.0,
        )
        .unwrap();
        let (u, v, z) = cam.project(&Point3::new(0.0, 0.0, 0.35)).unwrap();
        assert_relative_eq!(z, 0.5, epsilon = 1e-12);
        assert_relative_eq!(u, 320.5, epsilon = 1e-9);
        assert_relative_eq!(v, 240.5, epsilon = 1e-9);
        // Root +x appears to the right, root +z (the fingers) up.
        let (u, _, _) = cam.project(&Point3::new(0.01, 0.0, 0.35)).unwrap();
        let (_, v, _) = cam.project(&Point3::new(0.0, 0.0, 0.36)).unwrap();
        assert!(u > 320.5 && v < 240.5);
    }

    #[test]
    fn opencv_extrinsics_round_trip() {
        let cam = Camera::from_gazebo(
            [0.3, -0.35, 0.12],
            [0.0, -0.52, 2.2689],
            Intrinsics::teachnet(),
            0.05,
            3.0,
        )
        .unwrap();
        let inv = cam.pose.inverse();
        let r = inv.rotation.to_rotation_matrix().into_inner();
        let t = inv.translation.vector;
        let back = Camera::from_opencv(&r, &t, Intrinsics::teachnet(), 0.05, 3.0).unwrap();
        let p = Point3::new(0.02, -0.01, 0.3);
        let (a, b) = (cam.project(&p).unwrap(), back.project(&p).unwrap());
        assert_relative_eq!(a.0, b.0, epsilon = 1e-9);
        assert_relative_eq!(a.1, b.1, epsilon = 1e-9);
        let (u, v, z) = a;
        assert_relative_eq!(cam.back_project(u, v, z), p, epsilon = 1e-12);
    }

    #[test]
    fn crop_window_matches_deepprior_bounds() {
        let cam = Camera::new(Intrinsics::teachnet(), Isometry3::identity(), 0.05, 3.0).unwrap();
        let centre = Point3::new(0.03, -0.02, 0.5);
        let crop = cam.crop(&centre, 0.25, 100).unwrap();
        let (uc, vc, z) = cam.project(&centre).unwrap();
        let half = 0.125 * 554.255 / z;
        // The window's left/top edges map to crop coordinate -0.5, the right/bottom to 99.5.
        let edge = |u: f64, v: f64| crop.project(&cam.back_project(u, v, z)).unwrap();
        let (a, b, _) = edge(uc - half, vc - half);
        assert_relative_eq!(a, -0.5, epsilon = 1e-9);
        assert_relative_eq!(b, -0.5, epsilon = 1e-9);
        let (a, b, _) = edge(uc + half, vc + half);
        assert_relative_eq!(a, 99.5, epsilon = 1e-9);
        assert_relative_eq!(b, 99.5, epsilon = 1e-9);
    }

    #[test]
    fn points_at_or_behind_the_camera_plane_have_no_projection() {
        let cam = Camera::new(Intrinsics::teachnet(), Isometry3::identity(), 0.05, 3.0).unwrap();
        assert!(cam.project(&Point3::new(0.1, 0.0, 0.0)).is_none());
        assert!(cam.project(&Point3::new(0.1, 0.0, -1.0)).is_none());
        assert!(cam.project(&Point3::new(1.0, 0.0, 1e-320)).is_none());
        assert!(cam.project(&Point3::new(0.1, 0.0, 1e-6)).is_some());
    }

    #[test]
    fn rejects_bad_input() {
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(-5.0, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, f64::NAN, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, 0.0, 0.0, 0, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, 0.0, 0.0, 10, 100_000).is_err());
        // Positive and finite is not enough: the rays must stay finite in f32.
        assert!(Intrinsics::new(1e-300, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, 1e300, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, 1e300, 0.0, 10, 10).is_err());
        let k = Intrinsics::teachnet();
        assert!(Camera::from_gazebo([f64::NAN, 0.0, 0.0], [0.0; 3], k, 0.05, 3.0).is_err());
        assert!(Camera::from_gazebo([0.0; 3], [0.0; 3], k, 0.5, 0.1).is_err());
        assert!(Camera::from_gazebo([0.0; 3], [0.0; 3], k, 0.0, 1.0).is_err());
        let skew = Matrix3::new(1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Camera::from_opencv(&skew, &Vector3::zeros(), k, 0.05, 3.0).is_err());
        let mirror = Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Camera::from_opencv(&mirror, &Vector3::zeros(), k, 0.05, 3.0).is_err());
        assert!(Camera::from_gazebo([1e39, 0.0, 0.0], [0.0; 3], k, 0.05, 3.0).is_err());
        assert!(Camera::from_gazebo([0.0; 3], [0.0; 3], k, 0.05, 1e300).is_err());
        let cam = Camera::new(k, Isometry3::identity(), 0.05, 3.0).unwrap();
        assert!(cam.crop(&Point3::new(0.0, 0.0, -1.0), 0.25, 100).is_err());
        assert!(cam.crop(&Point3::new(0.0, 0.0, 1.0), 0.0, 100).is_err());
        assert!(cam.crop(&Point3::new(0.0, 0.0, 1.0), 0.25, 0).is_err());
    }
}
