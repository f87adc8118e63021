//! Depth rendering by ray casting (parry, closed forms, and a BVH per mesh):
//! cameras, posed scenes, crops.
//!
//! Conventions: cameras are OpenCV-style (x right, y down, z forward) with
//! poses camera-to-root; images are row-major `height x width`; depth is the
//! z-depth along the optical axis in metres (not the ray length), 0 where
//! nothing is hit; labels are the hit shape's label, -1 where nothing is hit.
pub mod batch;
pub mod bvh;
mod bvh_build;
pub mod camera;
mod closed;
mod meshes;
pub mod raster;
pub mod rays;
mod runs;
pub mod scene;
pub mod triangles;

pub use batch::{output_size, render_hand, render_scene, CropSpec};
pub use bvh::RayMesh;
pub use camera::{Camera, Intrinsics};
pub use raster::{render, render_with, Workspace};
pub use scene::{HandScene, Scene, SceneShape};

/// The nine TeachNet views as data (`assets/cameras/teachnet.json`).
pub const TEACHNET_VIEWS_JSON: &str = include_str!("../../../assets/cameras/teachnet.json");

#[cfg(test)]
mod bvh_tests;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod triangles_tests;
