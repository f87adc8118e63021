//! Triangle mesh files (STL binary/ASCII, OBJ, COLLADA) as parry `TriMesh`
//! shapes (each with its BVH), loaded with the `mesh-loader` crate and
//! cached by file (path, size, mtime) and scale, so that models sharing
//! meshes load each file once. Each also gets the renderer's ray BVH
//! ([`RayMesh`]), built here once rather than per pose or per render.
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::SystemTime;

use parry3d::math::Vec3;
use parry3d::shape::SharedShape;

use super::geometry::ShapeError;
use crate::limits::MAX_COORD;
use crate::render::RayMesh;

/// A loaded mesh: the parry shape, its triangle count and its ray BVH (of
/// the same triangles, in the same frame).
#[derive(Clone)]
pub struct LoadedMesh {
    pub shape: SharedShape,
    pub triangles: usize,
    pub rays: Arc<RayMesh>,
}

type Key = (PathBuf, [u64; 3], u64, Option<SystemTime>);

fn cache() -> &'static Mutex<HashMap<Key, LoadedMesh>> {
    static CACHE: OnceLock<Mutex<HashMap<Key, LoadedMesh>>> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// Loads a mesh file scaled per axis (all of its meshes merged into one).
pub fn load(path: &Path, scale: [f64; 3]) -> Result<LoadedMesh, ShapeError> {
    let name = path.display();
    if scale.iter().any(|s| !s.is_finite() || *s == 0.0) {
        return Err(ShapeError::Skipped(format!(
            "mesh '{name}': scale must be finite and non-zero, got {scale:?}"
        )));
    }
    let meta = std::fs::metadata(path).map_err(|e| format!("mesh '{name}': {e}"))?;
    let full = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    let key = (
        full,
        scale.map(f64::to_bits),
        meta.len(),
        meta.modified().ok(),
    );
    let lock = || cache().lock().unwrap_or_else(|e| e.into_inner());
    if let Some(hit) = lock().get(&key) {
        return Ok(hit.clone());
    }
    let loaded = read(path, scale)?;
    lock().insert(key, loaded.clone());
    Ok(loaded)
}

fn read(path: &Path, scale: [f64; 3]) -> Result<LoadedMesh, ShapeError> {
    let name = path.display();
    let bytes = std::fs::read(path).map_err(|e| format!("mesh '{name}': {e}"))?;
    let stl = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("stl"));
    if stl {
        check_stl_count(&bytes)
            .map_err(|why| ShapeError::Invalid(format!("mesh '{name}': {why}")))?;
    }
    let scene = mesh_loader::Loader::default()
        .load_from_slice(&bytes, path)
        .map_err(|e| format!("mesh '{name}': {e}"))?;
    let s = scale.map(|v| v as f32);
    let (mut vertices, mut indices) = (Vec::new(), Vec::new());
    // Merged here rather than by the loader, with offsets from vertex counts.
    for m in &scene.meshes {
        let base = vertices.len() as u32;
        for f in &m.faces {
            if f.iter().any(|&i| i as usize >= m.vertices.len()) {
                return Err(format!(
                    "mesh '{name}': face {f:?} indexes past {} vertices",
                    m.vertices.len()
                )
                .into());
            }
            indices.push([base + f[0], base + f[1], base + f[2]]);
        }
        for v in &m.vertices {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(format!("mesh '{name}': vertex {v:?} is not finite").into());
            }
            // Exact in f64, so the cast rounds like an f32 product would.
            let p: [f64; 3] = std::array::from_fn(|k| f64::from(v[k]) * f64::from(s[k]));
            if p.iter().any(|c| c.abs() > MAX_COORD) {
                return Err(ShapeError::Invalid(format!(
                    "mesh '{name}': vertex {v:?} scaled by {scale:?} is out of range \
                     (|x| <= {MAX_COORD:e} m)"
                )));
            }
            vertices.push(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
        }
    }
    if indices.is_empty() {
        return Err(format!("mesh '{name}' has no triangles").into());
    }
    let triangles = indices.len();
    let shape =
        SharedShape::trimesh(vertices, indices).map_err(|e| format!("mesh '{name}': {e}"))?;
    let mesh = shape.as_trimesh().expect("built as a trimesh");
    let rays = Arc::new(RayMesh::new(mesh.vertices(), mesh.indices()));
    Ok(LoadedMesh {
        shape,
        triangles,
        rays,
    })
}

/// A binary STL must hold the triangles its header counts: mesh-loader goes
/// by the file size, so a truncated file would load as a smaller mesh.
fn check_stl_count(bytes: &[u8]) -> Result<(), String> {
    let ascii = bytes.trim_ascii_start().starts_with(b"solid") && bytes.is_ascii();
    if ascii || bytes.len() < 84 {
        return Ok(());
    }
    let claimed = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    let held = (bytes.len() - 84) / 50;
    if claimed > held {
        return Err(format!(
            "binary STL header claims {claimed} triangles but the file holds {held} (truncated?)"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// A unit cube's 12 triangles as (vertices, faces).
    fn cube() -> (Vec<[f32; 3]>, Vec<[usize; 3]>) {
        let v: Vec<[f32; 3]> = (0..8)
            .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
            .collect();
        let f = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        (v, f)
    }

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
        p
    }

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("shadowmap-mesh-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn check_cube(m: &LoadedMesh, side: f32) {
        assert_eq!(m.triangles, 12);
        let aabb = m.shape.compute_local_aabb();
        assert!(
            (aabb.maxs - Vec3::splat(side)).abs().max_element() < 1e-6,
            "{aabb:?}"
        );
        assert!(aabb.mins.abs().max_element() < 1e-6);
    }

    #[test]
    fn loads_stl_binary_and_ascii_obj_and_collada() {
        let dir = tmpdir("fmt");
        let (v, f) = cube();
        let mut bin = vec![0u8; 80];
        bin.extend((f.len() as u32).to_le_bytes());
        let mut ascii = String::from("solid cube\n");
        for t in &f {
            bin.extend([0u8; 12]);
            ascii.push_str(" facet normal 0 0 0\n  outer loop\n");
            for &i in t {
                v[i].iter().for_each(|c| bin.extend(c.to_le_bytes()));
                ascii.push_str(&format!("   vertex {} {} {}\n", v[i][0], v[i][1], v[i][2]));
            }
            bin.extend([0u8; 2]);
            ascii.push_str("  endloop\n endfacet\n");
        }
        ascii.push_str("endsolid cube\n");
        check_cube(&load(&write(&dir, "b.stl", &bin), [0.5; 3]).unwrap(), 0.5);
        check_cube(
            &load(&write(&dir, "a.stl", ascii.as_bytes()), [1.0; 3]).unwrap(),
            1.0,
        );

        let mut obj = String::new();
        v.iter()
            .for_each(|p| obj.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2])));
        f.iter()
            .for_each(|t| obj.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1)));
        check_cube(
            &load(&write(&dir, "c.obj", obj.as_bytes()), [2.0; 3]).unwrap(),
            2.0,
        );

        let pos: Vec<String> = v.iter().flat_map(|p| p.map(|c| c.to_string())).collect();
        let idx: Vec<String> = f.iter().flatten().map(|i| i.to_string()).collect();
        let dae = format!(
            r##"<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="cube" name="cube"><mesh>
    <source id="cube-pos"><float_array id="cube-pos-array" count="24">{}</float_array>
      <technique_common><accessor source="#cube-pos-array" count="8" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="cube-vtx"><input semantic="POSITION" source="#cube-pos"/></vertices>
    <triangles count="12"><input semantic="VERTEX" source="#cube-vtx" offset="0"/><p>{}</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#cube"/></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>"##,
            pos.join(" "),
            idx.join(" ")
        );
        check_cube(
            &load(&write(&dir, "d.dae", dae.as_bytes()), [1.0; 3]).unwrap(),
            1.0,
        );
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn cache_returns_the_same_shape_and_bad_files_are_errors() {
        let dir = tmpdir("cache");
        let p = write(&dir, "t.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        let (a, b) = (load(&p, [1.0; 3]).unwrap(), load(&p, [1.0; 3]).unwrap());
        assert!(std::ptr::eq(
            &*a.shape as *const _ as *const u8,
            &*b.shape as *const _ as *const u8
        ));
        let c = load(&p, [2.0; 3]).unwrap();
        assert!(!std::ptr::eq(
            &*a.shape as *const _ as *const u8,
            &*c.shape as *const _ as *const u8
        ));
        let zero = load(&p, [0.0, 1.0, 1.0]).err().unwrap();
        assert!(zero.to_string().contains("scale"));
        assert!(load(&dir.join("missing.stl"), [1.0; 3]).is_err());
        let empty = write(&dir, "e.obj", b"# nothing\n");
        assert!(load(&empty, [1.0; 3]).is_err());
        let junk = write(&dir, "j.stl", b"solid x\n facet normal banana\n");
        assert!(load(&junk, [1.0; 3]).is_err());
        let odd = write(&dir, "x.xyz", b"1 2 3\n");
        assert!(load(&odd, [1.0; 3]).is_err());
        std::fs::remove_dir_all(dir).ok();
    }
}
