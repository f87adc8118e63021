//! The BVH against a brute-force search with the same triangle test, and
//! against parry's `TriMesh` cast.
use parry3d::math::Vec3;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::{TriMesh, Triangle};

use super::bvh::{RayMesh, Stack};

pub(super) fn lcg(state: &mut u64) -> f32 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 40) as f32) / (1u64 << 24) as f32 * 2.0 - 1.0
}

/// A closed, bumpy sphere (a grid in latitude/longitude) plus some loose
/// random triangles, axis-aligned flat ones among them.
pub(super) fn soup(seed: u64) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut s = seed;
    let (mut v, mut f) = (Vec::new(), Vec::new());
    let (rows, cols) = (24u32, 40u32);
    for i in 0..=rows {
        for j in 0..cols {
            let (th, ph) = (
                std::f32::consts::PI * i as f32 / rows as f32,
                std::f32::consts::TAU * j as f32 / cols as f32,
            );
            let r = 0.03 * (1.0 + 0.2 * (3.0 * ph).sin() * th.sin());
            v.push(Vec3::new(
                r * th.sin() * ph.cos(),
                r * th.sin() * ph.sin(),
                r * th.cos(),
            ));
        }
    }
    for i in 0..rows {
        for j in 0..cols {
            let (a, b) = (i * cols + j, i * cols + (j + 1) % cols);
            f.push([a, b, a + cols]);
            f.push([b, b + cols, a + cols]);
        }
    }
    for k in 0..300 {
        let c = Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.06;
        let base = v.len() as u32;
        for _ in 0..3 {
            let mut p = c + Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.01;
            if k % 5 == 0 {
                p.z = c.z; // flat in z: a zero-thickness box
            }
            v.push(p);
        }
        f.push([base, base + 1, base + 2]);
    }
    (v, f)
}

fn brute(v: &[Vec3], f: &[[u32; 3]], ray: &Ray, max: f32) -> Option<f32> {
    let mut best: Option<f32> = None;
    for t in f {
        let tri = Triangle::new(v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
        if let Some(toi) = tri.cast_local_ray(ray, max, false) {
            if toi < max && best.is_none_or(|b| toi < b) {
                best = Some(toi);
            }
        }
    }
    best
}

#[test]
fn bvh_nearest_hit_is_the_brute_force_one_bit_for_bit() {
    let (v, f) = soup(5);
    let mesh = RayMesh::new(&v, &f);
    assert_eq!(mesh.triangles(), f.len());
    let parry = TriMesh::new(v.clone(), f.clone()).unwrap();
    let mut s = 9u64;
    let mut stack = Stack::default();
    let (mut hits, mut parry_diff) = (0, 0);
    for k in 0..20000 {
        let o = Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.3;
        let target = Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.05;
        let mut dir = (target - o).normalize();
        if k % 7 == 0 {
            dir = Vec3::new(0.0, 0.0, if k % 2 == 0 { 1.0 } else { -1.0 }); // axis-aligned
        }
        let ray = Ray::new(o, dir);
        let max = if k % 3 == 0 { 0.25 } else { f32::MAX };
        let ours = mesh.cast(o, dir, max, &mut stack);
        assert_eq!(ours, brute(&v, &f, &ray, max), "ray {k}");
        hits += usize::from(ours.is_some());
        parry_diff += usize::from(ours != parry.cast_local_ray(&ray, max, false));
    }
    assert!(hits > 5000, "{hits} hits");
    // parry's own box tests may round a grazing ray away.
    assert!(parry_diff <= 2, "{parry_diff} rays differ from parry");
    // From inside the closed sphere every ray hits its wall.
    for k in 0..1000 {
        let dir = Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s) + 1e-3).normalize();
        let o = Vec3::splat(0.001 * (k % 3) as f32);
        assert!(mesh.cast(o, dir, 1.0, &mut stack).is_some());
    }
}

#[test]
fn tiny_and_empty_meshes() {
    let mut st = Stack::default();
    let v = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
    let one = RayMesh::new(&v, &[[0, 1, 2]]);
    let t = one
        .cast(Vec3::new(0.2, 0.2, -1.0), Vec3::Z, 10.0, &mut st)
        .unwrap();
    assert_eq!(t, 1.0);
    assert_eq!(
        one.cast(Vec3::new(0.2, 0.2, 1.0), Vec3::Z, 10.0, &mut st),
        None
    );
    assert_eq!(
        one.cast(Vec3::new(0.2, 0.2, -1.0), Vec3::Z, 0.5, &mut st),
        None
    );
    let none = RayMesh::new(&v, &[]);
    assert_eq!(none.cast(Vec3::ZERO, Vec3::Z, 1.0, &mut st), None);
    // Degenerate triangles are never hit.
    let flat = RayMesh::new(&[Vec3::ZERO, Vec3::X, Vec3::X * 2.0], &[[0, 1, 2]]);
    assert_eq!(
        flat.cast(Vec3::new(0.5, 0.0, -1.0), Vec3::Z, 10.0, &mut st),
        None
    );
}

/// Renders of meshes through their BVH equal parry's `TriMesh` renders
/// (the same scene with `mesh: None`) pixel for pixel from inside one mesh
/// (where the BVH is cast), and up to rounding from outside (where the
/// meshes are rasterized), with another mesh and a primitive in front.
#[test]
fn mesh_renders_equal_parry_renders() {
    use std::sync::Arc;

    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use parry3d::shape::SharedShape;

    use super::{render, Camera, Intrinsics, Scene, SceneShape};

    let (v, f) = soup(3);
    let shape = SharedShape::trimesh(v.clone(), f.clone()).unwrap();
    let bvh = Arc::new(RayMesh::new(&v, &f));
    let pose = |x: f64, y: f64, z: f64, a: f64| {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a),
        )
    };
    let mut fast = Scene::new();
    for (i, p) in [pose(0.0, 0.0, 0.4, 0.3), pose(0.03, 0.01, 0.33, -1.0)]
        .into_iter()
        .enumerate()
    {
        fast.shapes.push(SceneShape {
            shape: shape.clone(),
            pose: p,
            label: i as i32,
            mesh: Some(bvh.clone()),
        });
    }
    fast.push(SharedShape::ball(0.01), pose(-0.02, 0.0, 0.3, 0.0), 7)
        .unwrap();
    let mut slow = fast.clone();
    slow.shapes.iter_mut().for_each(|s| s.mesh = None);
    let k = Intrinsics::new(300.0, 300.0, 79.5, 59.5, 160, 120).unwrap();
    let views = [
        Isometry3::identity(),
        pose(0.0, 0.0, 0.4, 0.0), // inside the first mesh
        pose(0.4, 0.05, 0.4, -1.4),
    ];
    for (i, view) in views.into_iter().enumerate() {
        let cam = Camera::new(k, view, 0.01, 3.0).unwrap();
        let n = k.pixels();
        let (mut da, mut la, mut db, mut lb) = (vec![0.0; n], vec![0; n], vec![0.0; n], vec![0; n]);
        render(&fast, &cam, &mut da, Some(&mut la)).unwrap();
        render(&slow, &cam, &mut db, Some(&mut lb)).unwrap();
        let hit = da.iter().filter(|&&z| z > 0.0).count();
        assert!(hit > n / 10, "view {i}: {hit} pixels hit");
        if i != 1 {
            // Outside every mesh: rasterized, so depths agree up to rounding.
            super::triangles_tests::assert_close(&da, &la, &db, &lb, &format!("view {i}"));
            continue;
        }
        let differ = (0..n).filter(|&j| da[j] != db[j] || la[j] != lb[j]).count();
        // parry's own box tests may round a grazing ray away.
        assert!(differ <= 2, "view {i}: {differ} pixels differ");
    }
}
