//! Turns a parsed URDF into a [`HandModel`]: tree checks, topological joint
//! order, degrees of freedom in canonical order, mimic joints, geometry.
use std::collections::HashMap;

use nalgebra::{Unit, Vector3};

use super::geometry::{build_shape, origin_isometry, ShapeError};
use super::{Drive, HandModel, Joint, JointKind, Link, LoadOptions};
use crate::error::{Error, Result};
use crate::spec::{detect_shadow_prefix, SHADOW_JOINTS};

pub fn from_robot(robot: &urdf_rs::Robot, opts: &LoadOptions) -> Result<HandModel> {
    if robot.links.is_empty() {
        return Err(Error::Urdf("URDF has no links".into()));
    }
    let mut index = HashMap::new();
    for (i, l) in robot.links.iter().enumerate() {
        if index.insert(l.name.as_str(), i).is_some() {
            return Err(Error::Urdf(format!("duplicate link '{}'", l.name)));
        }
    }
    let link_of = |name: &str, joint: &str| {
        index
            .get(name)
            .copied()
            .ok_or_else(|| Error::Urdf(format!("joint '{joint}' refers to unknown link '{name}'")))
    };

    // Parent joint per link; a second parent means a cycle or a graph, not a tree.
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for (j, joint) in robot.joints.iter().enumerate() {
        let p = link_of(&joint.parent.link, &joint.name)?;
        let c = link_of(&joint.child.link, &joint.name)?;
        if parent_joint[c].replace(j).is_some() {
            return Err(Error::Urdf(format!(
                "link '{}' has more than one parent joint (the URDF is not a tree)",
                joint.child.link
            )));
        }
        children[p].push(j);
    }
    let roots: Vec<usize> = (0..robot.links.len())
        .filter(|&l| parent_joint[l].is_none())
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(Error::Urdf(
                "the URDF's joints form a cycle: no root link".into(),
            ))
        }
        many => {
            let names: Vec<&str> = many.iter().map(|&l| robot.links[l].name.as_str()).collect();
            return Err(Error::Urdf(format!(
                "URDF has several root links: {names:?}"
            )));
        }
    };

    // Breadth-first from the root gives a parent-before-child joint order.
    let mut order = Vec::with_capacity(robot.joints.len());
    let mut frontier = vec![root];
    while let Some(l) = frontier.pop() {
        for &j in &children[l] {
            order.push(j);
            frontier.push(link_of(&robot.joints[j].child.link, &robot.joints[j].name)?);
        }
    }
    if order.len() != robot.joints.len() {
        return Err(Error::Urdf(
            "the URDF's joints form a cycle not reachable from the root".into(),
        ));
    }

    let kind_of = |joint: &urdf_rs::Joint| match joint.joint_type {
        urdf_rs::JointType::Fixed => Ok(JointKind::Fixed),
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Ok(JointKind::Revolute),
        urdf_rs::JointType::Prismatic => Ok(JointKind::Prismatic),
        ref other => Err(Error::Urdf(format!(
            "joint '{}' has unsupported type {other:?}",
            joint.name
        ))),
    };

    // Degrees of freedom: moving, non-mimic joints; Shadow joints in canonical order.
    let moving: Vec<&urdf_rs::Joint> = order
        .iter()
        .map(|&j| &robot.joints[j])
        .filter(|j| !matches!(j.joint_type, urdf_rs::JointType::Fixed) && j.mimic.is_none())
        .collect();
    if moving.is_empty() {
        return Err(Error::Urdf("URDF has no movable joints".into()));
    }
    let prefix = detect_shadow_prefix(moving.iter().map(|j| j.name.as_str()));
    let mut dof_joints: Vec<&urdf_rs::Joint> = Vec::with_capacity(moving.len());
    if let Some(p) = &prefix {
        for name in SHADOW_JOINTS {
            let full = format!("{p}{name}");
            dof_joints.extend(moving.iter().find(|j| j.name == full));
        }
    }
    for j in &moving {
        if !dof_joints.iter().any(|d| d.name == j.name) {
            dof_joints.push(j);
        }
    }
    let dof_of: HashMap<&str, usize> = dof_joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.as_str(), i))
        .collect();
    let mut lower = Vec::with_capacity(dof_joints.len());
    let mut upper = Vec::with_capacity(dof_joints.len());
    for j in &dof_joints {
        let (lo, hi) = match j.joint_type {
            urdf_rs::JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
            _ => (j.limit.lower, j.limit.upper),
        };
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return Err(Error::Urdf(format!(
                "joint '{}' has invalid limits [{lo}, {hi}]",
                j.name
            )));
        }
        lower.push(lo);
        upper.push(hi);
    }

    let mut joints = Vec::with_capacity(order.len());
    let mut new_index = vec![0usize; robot.joints.len()];
    for (k, &j) in order.iter().enumerate() {
        new_index[j] = k;
        let uj = &robot.joints[j];
        let kind = kind_of(uj)?;
        let drive = match (&uj.mimic, kind) {
            (_, JointKind::Fixed) => Drive::None,
            (None, _) => Drive::Dof(dof_of[uj.name.as_str()]),
            (Some(m), _) => {
                let dof = *dof_of.get(m.joint.as_str()).ok_or_else(|| {
                    Error::Urdf(format!(
                        "joint '{}' mimics '{}', which is not an independent movable joint",
                        uj.name, m.joint
                    ))
                })?;
                Drive::Mimic {
                    dof,
                    multiplier: m.multiplier.unwrap_or(1.0),
                    offset: m.offset.unwrap_or(0.0),
                }
            }
        };
        let axis = Vector3::from(uj.axis.xyz.0);
        let axis = match kind {
            JointKind::Fixed => Vector3::z_axis(),
            _ => Unit::try_new(axis, 1e-9).ok_or_else(|| {
                Error::Urdf(format!("joint '{}' has a zero or invalid axis", uj.name))
            })?,
        };
        let origin = origin_isometry(&uj.origin);
        if !origin.translation.vector.iter().all(|v| v.is_finite())
            || !origin.rotation.coords.iter().all(|v| v.is_finite())
        {
            return Err(Error::Urdf(format!(
                "joint '{}' has a non-finite origin",
                uj.name
            )));
        }
        joints.push(Joint {
            name: uj.name.clone(),
            kind,
            parent: index[uj.parent.link.as_str()],
            child: index[uj.child.link.as_str()],
            origin,
            axis,
            drive,
        });
    }

    let mut warnings = Vec::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for (i, l) in robot.links.iter().enumerate() {
        let mut shapes = |items: Vec<(&urdf_rs::Geometry, &urdf_rs::Pose)>, what: &str| {
            let mut out = Vec::new();
            for (g, pose) in items {
                let at = || format!("link '{}' {what}", l.name);
                match build_shape(g, origin_isometry(pose), opts) {
                    Ok(s) => out.push(s),
                    Err(ShapeError::Skipped(why)) => warnings.push(format!("{}: {why}", at())),
                    Err(ShapeError::Invalid(why)) => {
                        return Err(Error::Urdf(format!("{}: {why}", at())))
                    }
                }
            }
            Ok(out)
        };
        let collision = shapes(
            l.collision
                .iter()
                .map(|c| (&c.geometry, &c.origin))
                .collect(),
            "collision",
        )?;
        let visual = shapes(
            l.visual.iter().map(|v| (&v.geometry, &v.origin)).collect(),
            "visual",
        )?;
        links.push(Link {
            name: l.name.clone(),
            parent_joint: parent_joint[i].map(|j| new_index[j]),
            collision,
            visual,
        });
    }

    // Moving joints from the root to each link, root first.
    let mut chains = vec![Vec::new(); links.len()];
    for (k, joint) in joints.iter().enumerate() {
        let mut chain = chains[joint.parent].clone();
        if joint.kind != JointKind::Fixed {
            chain.push(k);
        }
        chains[joint.child] = chain;
    }

    Ok(HandModel {
        name: robot.name.clone(),
        links,
        joints,
        dof_names: dof_joints.iter().map(|j| j.name.clone()).collect(),
        lower,
        upper,
        velocity: super::velocity::dof_velocities(&dof_joints, &robot.joints, &dof_of),
        root,
        shadow_prefix: prefix,
        geometry_warnings: warnings,
        chains,
    })
}
