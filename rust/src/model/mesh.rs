//! Triangle mesh files (STL, OBJ, COLLADA) as parry shapes.
use std::path::Path;

use parry3d::shape::SharedShape;

/// A loaded mesh: the parry shape and its triangle count.
pub struct LoadedMesh {
    pub shape: SharedShape,
    pub triangles: usize,
}

/// Loads a mesh file scaled per axis. Not implemented yet: the mesh loaders
/// arrive with the renderer, and until then meshes are reported as missing.
pub fn load(path: &Path, _scale: [f64; 3]) -> Result<LoadedMesh, String> {
    Err(format!(
        "mesh loading is not available yet ('{}')",
        path.display()
    ))
}
