//! Rasterized meshes against parry's ray casts of the same `TriMesh`.
use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;

use super::bvh::RayMesh;
use super::bvh_tests::soup;
use super::raster::Rect;
use super::triangles;
use super::{render, Camera, Intrinsics, Scene, SceneShape};

/// Two renders agree: the same pixels hit but for a few grazing ones on
/// silhouettes; depths within f32 rounding of two exact constructions of
/// the same crossing: 2e-6 relative for 99 % of pixels (measured: a median
/// of 1e-7, an ulp), 1e-4 on grazing ones (measured up to 2.4e-5); the
/// same labels. `a` is the rasterized render; the only bigger depth
/// differences allowed are where parry's cast slips between two triangles
/// of a closed surface and sees the far side (`a` nearer), at most 2.
pub(super) fn assert_close(da: &[f32], la: &[i32], db: &[f32], lb: &[i32], what: &str) {
    let n = da.len();
    let hit = da.iter().filter(|&&z| z > 0.0).count();
    let silhouette = (0..n).filter(|&j| (da[j] > 0.0) != (db[j] > 0.0)).count();
    assert!(
        silhouette <= 3,
        "{what}: {silhouette} of {hit} pixels hit by one only"
    );
    let mut rels = Vec::new();
    let (mut through, mut labels) = (0, 0);
    for j in (0..n).filter(|&j| da[j] > 0.0 && db[j] > 0.0) {
        let rel = (da[j] - db[j]).abs() / db[j];
        if rel > 1e-4 {
            assert!(
                da[j] < db[j],
                "{what}: pixel {j} at {} m, parry {} m",
                da[j],
                db[j]
            );
            through += 1;
            continue;
        }
        rels.push(rel);
        // Where two surfaces cross, rounding may pick either.
        labels += usize::from(la[j] != lb[j] && rel > 1e-6);
    }
    assert!(
        through <= 2,
        "{what}: parry sees through at {through} pixels"
    );
    rels.sort_by(f32::total_cmp);
    let typical = rels[(rels.len() - 1) * 99 / 100];
    assert!(
        typical <= 2e-6,
        "{what}: 1 % of depths differ by {typical:e} relative"
    );
    assert!(labels == 0, "{what}: {labels} labels differ");
}

fn pose(x: f64, y: f64, z: f64, axis: Vector3<f64>, a: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), a),
    )
}

/// `n` random poses of a mesh 0.2-0.3 m in front of the camera, from `seed`.
fn poses(seed: u64, n: usize) -> Vec<Isometry3<f64>> {
    let mut s = seed;
    let mut r = || super::bvh_tests::lcg(&mut s) as f64;
    (0..n)
        .map(|_| {
            let (x, y, z) = (0.02 * r(), 0.02 * r(), 0.25 + 0.05 * r());
            pose(x, y, z, Vector3::new(r(), r(), r() + 0.01), 3.0 * r())
        })
        .collect()
}

/// Renders `faces` of the soup from many poses, rasterized and with parry.
fn compare(faces: usize, check: impl Fn(&[f32], &[i32], &[f32], &[i32], &str)) {
    let (v, mut f) = soup(11);
    f.truncate(faces);
    let shape = SharedShape::trimesh(v.clone(), f.clone()).unwrap();
    let bvh = Arc::new(RayMesh::new(&v, &f));
    let k = Intrinsics::new(240.0, 250.0, 50.3, 49.7, 100, 100).unwrap();
    for (i, p) in poses(7, 24).into_iter().enumerate() {
        let mut slow = Scene::new();
        slow.shapes.push(SceneShape {
            shape: shape.clone(),
            pose: p,
            label: 3,
            mesh: None,
        });
        let cam = Camera::new(k, Isometry3::identity(), 0.05, 2.0).unwrap();
        let n = k.pixels();
        let (mut da, mut la, mut db, mut lb) =
            (vec![0.0; n], vec![-1; n], vec![0.0; n], vec![0; n]);
        render(&slow, &cam, &mut db, Some(&mut lb)).unwrap();
        // The rasterizer itself, over the whole image (the camera is the root).
        assert!(triangles::drawable(&bvh, &p, &cam));
        let all = Rect {
            u0: 0,
            u1: 99,
            v0: 0,
            v1: 99,
        };
        let mut ws = triangles::Scratch::default();
        triangles::draw(
            &bvh,
            &mut ws,
            &p,
            &cam,
            all,
            false,
            &mut da,
            Some((&mut la, 3)),
        );
        check(&da, &la, &db, &lb, &format!("pose {i}"));
    }
}

#[test]
fn rasterized_meshes_match_ray_casts() {
    compare(usize::MAX, assert_close);
}

/// A closed mesh leaves no pinholes: every pixel inside its silhouette is
/// drawn, even where the centre falls on an edge shared by two triangles.
#[test]
fn rasterized_closed_meshes_are_watertight() {
    let sphere = 24 * 40 * 2; // the soup's closed part
    compare(sphere, |da, la, db, lb, what| {
        let w = 100;
        let holes = (w + 1..da.len() - w - 1)
            .filter(|&j| da[j] == 0.0 && [j - 1, j + 1, j - w, j + w].iter().all(|&n| da[n] > 0.0))
            .count();
        assert_eq!(holes, 0, "{what}: pinholes");
        assert_close(da, la, db, lb, what);
    });
}

/// The soup's closed sphere turned outward, less `holes` of its faces:
/// vertices, faces.
fn sphere(holes: &[usize]) -> (Vec<parry3d::math::Vec3>, Vec<[u32; 3]>) {
    let (v, mut f) = soup(11);
    f.truncate(24 * 40 * 2);
    let mut f: Vec<[u32; 3]> = f.iter().map(|t| [t[0], t[2], t[1]]).collect();
    for &h in holes.iter().rev() {
        f.remove(h);
    }
    (v, f)
}

/// Renders the mesh from many poses through the renderer (which draws a
/// solid front faces only, and ray casts what shows through its holes)
/// and with parry's `TriMesh`; `check` compares each pair.
fn render_both(v: Vec<parry3d::math::Vec3>, f: Vec<[u32; 3]>, poses: usize) {
    let shape = SharedShape::trimesh(v.clone(), f.clone()).unwrap();
    let bvh = Arc::new(RayMesh::new(&v, &f));
    let k = Intrinsics::new(240.0, 250.0, 50.3, 49.7, 100, 100).unwrap();
    let cam = Camera::new(k, Isometry3::identity(), 0.05, 2.0).unwrap();
    for (i, p) in self::poses(5, poses).into_iter().enumerate() {
        let n = k.pixels();
        let mut out = [(vec![0.0; n], vec![0; n]), (vec![0.0; n], vec![0; n])];
        for (mesh, (d, l)) in [Some(bvh.clone()), None].into_iter().zip(&mut out) {
            let mut scene = Scene::new();
            scene.shapes.push(SceneShape {
                shape: shape.clone(),
                pose: p,
                label: 3,
                mesh,
            });
            render(&scene, &cam, d, Some(l)).unwrap();
        }
        let [(da, la), (db, lb)] = &out;
        assert_close(da, la, db, lb, &format!("pose {i}"));
    }
}

#[test]
fn solids_drawn_front_faces_only_match_ray_casts() {
    let (v, f) = sphere(&[]);
    let bvh = RayMesh::new(&v, &f);
    // f32's sin(pi) is not 0: the south pole is a ring 3 nm wide, a hole.
    let holes = &bvh.raster.solid().expect("a solid").holes;
    assert_eq!(holes.len(), 1);
    assert!((holes[0].hi - holes[0].lo).max_element() < 1e-6);
    // The soup's own winding is inward: not a solid, drawn both sides.
    let (v0, f0) = soup(11);
    assert!(RayMesh::new(&v0, &f0[..24 * 40 * 2])
        .raster
        .solid()
        .is_none());
    render_both(v, f, 24);
}

#[test]
fn holes_in_a_solid_are_seen_through() {
    // Three faces out of the equator: the far wall's inside shows there.
    let (v, f) = sphere(&[960, 961, 1001]);
    let bvh = RayMesh::new(&v, &f);
    let holes = bvh.raster.solid().expect("a solid with small holes");
    assert_eq!(holes.holes.len(), 3, "two, and the south pole's");
    render_both(v, f, 48);
}
