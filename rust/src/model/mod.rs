//! The immutable hand model: links, joints, limits and link geometry, built
//! from a URDF. Scratch state for computations lives in [`crate::Data`].
mod build;
pub mod geometry;
mod mesh;
mod urdf;
mod validate;
mod velocity;

use nalgebra::{Isometry3, Unit, Vector3};

pub use geometry::{LinkShape, Primitive, ShapeError};
pub use urdf::LoadOptions;
pub use velocity::DEFAULT_VELOCITY;

use crate::error::{Error, Result};

/// How a joint moves its child link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Fixed,
    Revolute,
    Prismatic,
}

/// Where a joint's value comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Fixed joints.
    None,
    /// An independent degree of freedom: `q[dof]`.
    Dof(usize),
    /// URDF mimic: `multiplier * q[dof] + offset`.
    Mimic {
        dof: usize,
        multiplier: f64,
        offset: f64,
    },
}

#[derive(Debug, Clone)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub parent: usize,
    pub child: usize,
    /// Joint frame in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Motion axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    pub drive: Drive,
}

#[derive(Debug, Clone)]
pub struct Link {
    pub name: String,
    /// Index into [`HandModel::joints`]; `None` for the root.
    pub parent_joint: Option<usize>,
    pub collision: Vec<LinkShape>,
    pub visual: Vec<LinkShape>,
}

/// A kinematic tree with named degrees of freedom. Immutable once built, so
/// one model can be shared by every thread.
#[derive(Debug, Clone)]
pub struct HandModel {
    pub name: String,
    pub links: Vec<Link>,
    /// Topologically sorted: a joint's parent link is posed before its child.
    pub joints: Vec<Joint>,
    pub dof_names: Vec<String>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Velocity limit per dof from the URDF (rad/s; [`DEFAULT_VELOCITY`] where none is declared).
    pub velocity: Vec<f64>,
    pub root: usize,
    /// Prefix of the Shadow joint names in this URDF (`rh_`), if it is a Shadow hand.
    pub shadow_prefix: Option<String>,
    /// Geometry that could not be loaded (missing meshes...), one line each.
    pub geometry_warnings: Vec<String>,
    /// For each link, the indices of the moving joints from the root down to it.
    pub chains: Vec<Vec<usize>>,
}

/// The bundled Shadow hand URDF, the same file as `assets/shadow_hand_right.urdf`.
pub const SHADOW_HAND_URDF: &str = include_str!("../../../assets/shadow_hand_right.urdf");

impl HandModel {
    /// The bundled right Shadow hand with primitive geometry.
    pub fn shadow_hand() -> Self {
        // The asset is part of the crate and covered by tests.
        Self::from_urdf_str(SHADOW_HAND_URDF, &LoadOptions::default())
            .expect("bundled URDF is valid")
    }

    pub fn from_urdf_str(xml: &str, opts: &LoadOptions) -> Result<Self> {
        let robot = urdf::parse(xml)?;
        validate::robot(&robot)?;
        build::from_robot(&robot, opts)
    }

    pub fn from_urdf_file(path: &std::path::Path, opts: &LoadOptions) -> Result<Self> {
        let xml = std::fs::read_to_string(path)
            .map_err(|e| Error::Urdf(format!("cannot read {}: {e}", path.display())))?;
        let mut opts = opts.clone();
        if opts.base_dir.is_none() {
            opts.base_dir = path.parent().map(|p| p.to_path_buf());
        }
        Self::from_urdf_str(&xml, &opts)
    }

    pub fn dof(&self) -> usize {
        self.dof_names.len()
    }

    /// Link index by name; Shadow links also resolve without their prefix.
    pub fn link_index(&self, name: &str) -> Result<usize> {
        let found = self.links.iter().position(|l| l.name == name).or_else(|| {
            let p = self.shadow_prefix.as_deref().filter(|p| !p.is_empty())?;
            let with = format!("{}{}", p.to_lowercase(), name);
            self.links.iter().position(|l| l.name == with)
        });
        found.ok_or_else(|| Error::UnknownLink(name.to_string()))
    }

    /// Degree-of-freedom index by joint name (prefix optional for Shadow hands).
    pub fn dof_index(&self, name: &str) -> Result<usize> {
        let found = self.dof_names.iter().position(|n| n == name).or_else(|| {
            let p = self.shadow_prefix.as_deref()?;
            self.dof_names
                .iter()
                .position(|n| *n == format!("{p}{name}"))
        });
        found.ok_or_else(|| Error::UnknownJoint(name.to_string()))
    }

    /// Value of joint `j` for configuration `q`.
    #[inline]
    pub fn joint_value(&self, j: usize, q: &[f64]) -> f64 {
        match self.joints[j].drive {
            Drive::None => 0.0,
            Drive::Dof(d) => q[d],
            Drive::Mimic {
                dof,
                multiplier,
                offset,
            } => multiplier * q[dof] + offset,
        }
    }

    /// Checks a configuration's length and finiteness.
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::Shape {
                what: "joint vector q".into(),
                expected: format!("{} values", self.dof()),
                got: format!("{}", q.len()),
            });
        }
        crate::error::check_finite("joint vector q", q)
    }

    /// Clamps `q` into the joint limits in place.
    pub fn clamp(&self, q: &mut [f64]) {
        for ((v, lo), hi) in q.iter_mut().zip(&self.lower).zip(&self.upper) {
            *v = v.clamp(*lo, *hi);
        }
    }
}

#[cfg(test)]
mod tests;
