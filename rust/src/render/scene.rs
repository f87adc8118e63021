//! What the renderer draws: parry shapes with poses in the root frame and an
//! integer label each (the link index for a hand). Any posed set of shapes
//! works, so the synthetic human hand renders through the same code.
use std::sync::Arc;

use nalgebra::Isometry3;
use parry3d::shape::SharedShape;

use super::bvh::RayMesh;

use crate::error::{Error, Result};
use crate::kinematics::Data;
use crate::model::HandModel;

#[derive(Clone)]
pub struct SceneShape {
    pub shape: SharedShape,
    /// Shape frame in the root frame.
    pub pose: Isometry3<f64>,
    /// Written to the label image where this shape is the nearest hit; >= 0.
    pub label: i32,
    /// For a mesh, its ray BVH (same frame as `shape`, built at load), cast
    /// instead of parry's; `None` casts `shape` with parry.
    pub mesh: Option<Arc<RayMesh>>,
}

/// A posed set of shapes.
#[derive(Clone, Default)]
pub struct Scene {
    pub shapes: Vec<SceneShape>,
}

impl Scene {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a shape, checking its pose and label.
    pub fn push(&mut self, shape: SharedShape, pose: Isometry3<f64>, label: i32) -> Result<()> {
        let t = pose.translation.vector;
        if !t
            .iter()
            .chain(pose.rotation.coords.iter())
            .all(|v| v.is_finite())
        {
            return Err(Error::NonFinite {
                what: "scene shape pose".into(),
                index: self.shapes.len(),
            });
        }
        crate::limits::check_coords("scene shape position", t.as_slice())?;
        if label < 0 {
            return Err(Error::Invalid(format!(
                "scene label must be >= 0, got {label}"
            )));
        }
        self.shapes.push(SceneShape {
            shape,
            pose,
            label,
            mesh: None,
        });
        Ok(())
    }
}

/// A hand's shapes, posed from a [`Data`] without allocating: each link's
/// visual shapes, or its collision shapes where it has no visual ones.
#[derive(Clone)]
pub struct HandScene {
    pub scene: Scene,
    /// Per scene shape: its link and its origin in the link frame.
    attach: Vec<(usize, Isometry3<f64>)>,
}

impl HandScene {
    pub fn new(model: &HandModel) -> Self {
        let mut scene = Scene::new();
        let mut attach = Vec::new();
        for (i, link) in model.links.iter().enumerate() {
            let shapes = if link.visual.is_empty() {
                &link.collision
            } else {
                &link.visual
            };
            for s in shapes {
                scene.shapes.push(SceneShape {
                    shape: s.shape.clone(),
                    pose: s.origin,
                    label: i as i32,
                    mesh: s.ray_mesh.clone(),
                });
                attach.push((i, s.origin));
            }
        }
        HandScene { scene, attach }
    }

    /// Poses the shapes after `model.forward(q, data)`.
    pub fn update(&mut self, data: &Data) {
        for (s, (link, origin)) in self.scene.shapes.iter_mut().zip(&self.attach) {
            s.pose = data.poses[*link] * origin;
        }
    }
}
