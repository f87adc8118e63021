//! Checks on a parsed URDF before anything is built, each naming the joint
//! or link: unique joint names, finite mimic terms and limits, and every
//! length, origin and scale within [`crate::limits::MAX_COORD`] (geometry is cast to f32
//! for parry, where 1e39 is already infinite).
use std::collections::HashSet;

use crate::error::{Error, Result};

pub fn robot(robot: &urdf_rs::Robot) -> Result<()> {
    let mut names = HashSet::new();
    for j in &robot.joints {
        if !names.insert(j.name.as_str()) {
            return Err(Error::Urdf(format!(
                "duplicate joint '{}': joint names must be unique",
                j.name
            )));
        }
        joint(j)?;
    }
    for l in &robot.links {
        let shapes = l.visual.iter().map(|v| ("visual", &v.geometry, &v.origin));
        let shapes = shapes.chain(
            l.collision
                .iter()
                .map(|c| ("collision", &c.geometry, &c.origin)),
        );
        for (what, g, origin) in shapes {
            let at = |field: &str| format!("link '{}' {what} {field}", l.name);
            pose(origin, &at)?;
            geometry(g, &at)?;
        }
    }
    Ok(())
}

fn joint(j: &urdf_rs::Joint) -> Result<()> {
    let at = |field: &str| format!("joint '{}' {field}", j.name);
    pose(&j.origin, &at)?;
    bounded(&at("axis"), &j.axis.xyz.0)?;
    if let Some(m) = &j.mimic {
        bounded(&at("mimic multiplier"), &[m.multiplier.unwrap_or(1.0)])?;
        bounded(&at("mimic offset"), &[m.offset.unwrap_or(0.0)])?;
    }
    use urdf_rs::JointType as T;
    if matches!(j.joint_type, T::Revolute | T::Prismatic) {
        let (lo, hi) = (j.limit.lower, j.limit.upper);
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(Error::Urdf(format!(
                "joint '{}' ({:?}) has non-finite limits [{lo}, {hi}]: limits are required \
                 (an unlimited revolute joint is type \"continuous\")",
                j.name, j.joint_type
            )));
        }
        bounded(&at("limits"), &[lo, hi])?;
    }
    Ok(())
}

fn pose(p: &urdf_rs::Pose, at: &dyn Fn(&str) -> String) -> Result<()> {
    bounded(&at("origin xyz"), &p.xyz.0)?;
    bounded(&at("origin rpy"), &p.rpy.0)
}

fn geometry(g: &urdf_rs::Geometry, at: &dyn Fn(&str) -> String) -> Result<()> {
    use urdf_rs::Geometry as G;
    match g {
        G::Box { size } => bounded(&at("box size"), &size.0),
        G::Sphere { radius } => bounded(&at("sphere radius"), &[*radius]),
        G::Cylinder { radius, length } => bounded(&at("cylinder size"), &[*radius, *length]),
        G::Capsule { radius, length } => bounded(&at("capsule size"), &[*radius, *length]),
        G::Mesh { scale, .. } => bounded(&at("mesh scale"), &scale.map_or([1.0; 3], |s| s.0)),
    }
}

/// Finite and at most [`MAX_COORD`] in magnitude, or an error naming `what`.
fn bounded(what: &str, v: &[f64]) -> Result<()> {
    crate::limits::check_coords(what, v).map_err(|e| match e {
        Error::Invalid(m) => Error::Urdf(m),
        e => e,
    })
}
