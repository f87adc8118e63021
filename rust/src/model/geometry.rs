//! Link geometry: URDF shapes as parry shapes in the link frame.
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Rot3, Vec3};
use parry3d::shape::SharedShape;

use std::sync::Arc;

use super::urdf::LoadOptions;
use crate::render::RayMesh;

/// What a shape was built from, kept for exact analytic use (collision
/// fast paths, tests) beside the parry shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Primitive {
    Box {
        half_extents: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    /// Along the shape frame's z axis, centred.
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    /// Along the shape frame's z axis, centred; `half_length` of the straight part.
    Capsule {
        radius: f64,
        half_length: f64,
    },
    Mesh {
        path: String,
        triangles: usize,
    },
}

/// Why a URDF shape was not built: `Skipped` (a missing or unreadable
/// file) leaves the link without it and a warning; `Invalid` (a file that
/// lies about its content, out-of-range geometry, a path leaving its
/// package) fails the load.
#[derive(Debug, Clone, PartialEq)]
pub enum ShapeError {
    Skipped(String),
    Invalid(String),
}

impl From<String> for ShapeError {
    fn from(why: String) -> Self {
        ShapeError::Skipped(why)
    }
}

impl std::fmt::Display for ShapeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ShapeError::Skipped(why) | ShapeError::Invalid(why) => f.write_str(why),
        }
    }
}

#[derive(Clone)]
pub struct LinkShape {
    /// Shape frame in the link frame.
    pub origin: Isometry3<f64>,
    pub primitive: Primitive,
    pub shape: SharedShape,
    /// A mesh's ray BVH (shape frame), built at load; `None` for primitives.
    pub ray_mesh: Option<Arc<RayMesh>>,
}

impl std::fmt::Debug for LinkShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LinkShape")
            .field("origin", &self.origin)
            .field("primitive", &self.primitive)
            .finish()
    }
}

/// nalgebra f64 pose to parry's f32 pose.
pub fn to_parry_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// URDF `origin` (xyz, fixed-axis rpy) as an isometry.
pub fn origin_isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, yw] = pose.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yw),
    )
}

/// Builds one URDF geometry; `Err` says why it could not be built.
pub fn build_shape(
    geom: &urdf_rs::Geometry,
    origin: Isometry3<f64>,
    opts: &LoadOptions,
) -> Result<LinkShape, ShapeError> {
    let positive = |v: f64, what: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(ShapeError::Skipped(format!(
                "{what} must be positive and finite, got {v}"
            )))
        }
    };
    let mut ray_mesh = None;
    let (primitive, shape, origin) = match geom {
        urdf_rs::Geometry::Box { size } => {
            let [x, y, z] = size.0;
            let h = [
                positive(x, "box size")? / 2.0,
                positive(y, "box size")? / 2.0,
                positive(z, "box size")? / 2.0,
            ];
            let shape = SharedShape::cuboid(h[0] as f32, h[1] as f32, h[2] as f32);
            (Primitive::Box { half_extents: h }, shape, origin)
        }
        urdf_rs::Geometry::Sphere { radius } => {
            let r = positive(*radius, "sphere radius")?;
            (
                Primitive::Sphere { radius: r },
                SharedShape::ball(r as f32),
                origin,
            )
        }
        urdf_rs::Geometry::Cylinder { radius, length } => {
            let r = positive(*radius, "cylinder radius")?;
            let h = positive(*length, "cylinder length")? / 2.0;
            // parry's cylinder runs along y, URDF's along z.
            let to_y =
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
            let shape = SharedShape::cylinder(h as f32, r as f32);
            let prim = Primitive::Cylinder {
                radius: r,
                half_length: h,
            };
            (
                prim,
                shape,
                origin * Isometry3::from_parts(Translation3::identity(), to_y),
            )
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            let r = positive(*radius, "capsule radius")?;
            let h = positive(*length, "capsule length")? / 2.0;
            let prim = Primitive::Capsule {
                radius: r,
                half_length: h,
            };
            (prim, SharedShape::capsule_z(h as f32, r as f32), origin)
        }
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let path = opts.resolve(filename)?;
            let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
            let mesh = super::mesh::load(&path, scale)?;
            let prim = Primitive::Mesh {
                path: path.display().to_string(),
                triangles: mesh.triangles,
            };
            ray_mesh = Some(mesh.rays);
            (prim, mesh.shape, origin)
        }
    };
    Ok(LinkShape {
        origin,
        primitive,
        shape,
        ray_mesh,
    })
}
