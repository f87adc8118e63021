//! Renderer tests against analytic scenes and the hand's kinematics.
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;

use super::*;
use crate::model::geometry::to_parry_pose;
use crate::{Data, HandModel};

fn cam(w: usize, h: usize, f: f64) -> Camera {
    let k = Intrinsics::new(f, f, (w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0, w, h).unwrap();
    Camera::new(k, Isometry3::identity(), 0.05, 3.0).unwrap()
}

fn draw(scene: &Scene, c: &Camera) -> (Vec<f32>, Vec<i32>) {
    let n = c.intrinsics.pixels();
    let (mut d, mut l) = (vec![0.0; n], vec![0; n]);
    render(scene, c, &mut d, Some(&mut l)).unwrap();
    (d, l)
}

/// Camera-frame unit-z-scaled ray direction through pixel (u, v).
fn ray_dir(c: &Camera, u: usize, v: usize) -> Vector3<f64> {
    let k = &c.intrinsics;
    Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0)
}

#[test]
fn sphere_depth_and_silhouette_are_exact() {
    let (r, centre) = (0.1, Vector3::new(0.02, -0.03, 0.8));
    let mut s = Scene::new();
    s.push(
        SharedShape::ball(r as f32),
        Isometry3::translation(centre.x, centre.y, centre.z),
        7,
    )
    .unwrap();
    let c = cam(81, 61, 120.0);
    let (d, l) = draw(&s, &c);
    let mut hits = 0;
    for v in 0..61 {
        for u in 0..81 {
            let dir = ray_dir(&c, u, v);
            // |t dir - centre|^2 = r^2, nearest root; t is the z-depth as dir.z = 1.
            let (a, b, cc) = (
                dir.norm_squared(),
                dir.dot(&centre),
                centre.norm_squared() - r * r,
            );
            let disc = b * b - a * cc;
            let i = v * 81 + u;
            if disc.abs() < 1e-5 {
                continue; // grazing ray: too close to the silhouette to call
            }
            if disc > 0.0 {
                let z = (b - disc.sqrt()) / a;
                assert!(
                    (d[i] as f64 - z).abs() < 1e-4,
                    "pixel ({u},{v}): {} vs {z}",
                    d[i]
                );
                assert_eq!(l[i], 7);
                hits += 1;
            } else {
                assert_eq!((d[i], l[i]), (0.0, -1), "pixel ({u},{v}) should miss");
            }
        }
    }
    assert!(hits > 200, "sphere covers {hits} pixels");
}

#[test]
fn facing_box_gives_constant_z_depth_not_ray_length() {
    let mut s = Scene::new();
    s.push(
        SharedShape::cuboid(0.2, 0.15, 0.05),
        Isometry3::translation(0.0, 0.0, 1.0),
        0,
    )
    .unwrap();
    let c = cam(101, 101, 100.0);
    let (d, _) = draw(&s, &c);
    // The box's front face z = 0.95 covers |x| < 0.2 z, |y| < 0.15 z.
    for (u, v) in [(50, 50), (60, 50), (50, 62), (68, 36), (32, 64)] {
        let i = v * 101 + u;
        assert!((d[i] - 0.95).abs() < 1e-4, "pixel ({u},{v}): {}", d[i]);
        let ray_len = 0.95 * ray_dir(&c, u, v).norm();
        assert!(u == 50 && v == 50 || ray_len - 0.95 > 1e-3);
    }
    assert_eq!(d[50 * 101 + 80], 0.0); // x = 0.3 z, beside the box
}

#[test]
fn rotated_box_matches_slab_intersection() {
    let h = Vector3::new(0.06, 0.04, 0.08);
    let pose = Isometry3::from_parts(
        Translation3::new(-0.03, 0.02, 0.6),
        UnitQuaternion::from_euler_angles(0.4, -0.7, 0.3),
    );
    let mut s = Scene::new();
    s.push(
        SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32),
        pose,
        3,
    )
    .unwrap();
    let c = cam(64, 48, 60.0);
    let (d, _) = draw(&s, &c);
    let mut hits = 0;
    for v in 0..48 {
        for u in 0..64 {
            // Slab test in the box frame, f64.
            let o = pose.inverse_transform_point(&Point3::origin()).coords;
            let dir = pose.inverse_transform_vector(&ray_dir(&c, u, v));
            let (mut t0, mut t1) = (f64::MIN, f64::MAX);
            for a in 0..3 {
                let (ta, tb) = ((-h[a] - o[a]) / dir[a], (h[a] - o[a]) / dir[a]);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            let i = v * 64 + u;
            if (t1 - t0).abs() < 1e-4 {
                continue;
            }
            if t0 < t1 {
                assert!(
                    (d[i] as f64 - t0).abs() < 1e-4,
                    "pixel ({u},{v}): {} vs {t0}",
                    d[i]
                );
                hits += 1;
            } else {
                assert_eq!(d[i], 0.0, "pixel ({u},{v}) should miss");
            }
        }
    }
    assert!(hits > 100);
}

#[test]
fn nearest_shape_wins_and_other_primitives_render() {
    let mut s = Scene::new();
    s.push(
        SharedShape::cuboid(0.3, 0.3, 0.01),
        Isometry3::translation(0.0, 0.0, 1.0),
        0,
    )
    .unwrap();
    s.push(
        SharedShape::capsule_z(0.05, 0.03),
        Isometry3::translation(-0.1, 0.0, 0.7),
        1,
    )
    .unwrap();
    // parry cylinders run along y; this one faces the camera with its side.
    s.push(
        SharedShape::cylinder(0.05, 0.04),
        Isometry3::translation(0.1, 0.0, 0.7),
        2,
    )
    .unwrap();
    let pts = [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.05, 0.0, 0.0),
        Point3::new(0.0, 0.05, 0.0),
        Point3::new(0.0, 0.0, 0.05),
    ];
    let hull =
        SharedShape::convex_hull(&pts.map(|p| parry3d::math::Vec3::new(p.x, p.y, p.z))).unwrap();
    s.push(hull, Isometry3::translation(0.0, 0.1, 0.5), 3)
        .unwrap();
    let c = cam(101, 101, 100.0);
    let (d, l) = draw(&s, &c);
    let at = |x: f64, y: f64, z: f64| {
        let (u, v) = (
            (50.0 + 100.0 * x / z).round() as usize,
            (50.0 + 100.0 * y / z).round() as usize,
        );
        (d[v * 101 + u], l[v * 101 + u])
    };
    // Seen along its axis: the cap's apex is at 0.7 - 0.05 - 0.03.
    let (z, lab) = at(-0.1, 0.0, 0.62);
    assert_eq!(lab, 1);
    assert!((z - 0.62).abs() < 1e-3, "capsule front {z}");
    let (z, lab) = at(0.1, 0.0, 0.66);
    assert_eq!(lab, 2);
    assert!((z - 0.66).abs() < 1e-3, "cylinder front {z}");
    assert_eq!(at(0.01, 0.11, 0.5).1, 3);
    assert_eq!(at(0.2, -0.2, 0.99), (0.99, 0));
}

#[test]
fn empty_scene_and_bad_buffers() {
    let c = cam(10, 8, 10.0);
    let mut d = vec![1.0; 80];
    render(&Scene::new(), &c, &mut d, None).unwrap();
    assert!(d.iter().all(|&z| z == 0.0));
    assert!(render(&Scene::new(), &c, &mut [0.0; 79], None).is_err());
    let mut s = Scene::new();
    let bad = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(s.push(SharedShape::ball(0.1), bad, 0).is_err());
    assert!(s
        .push(SharedShape::ball(0.1), Isometry3::identity(), -2)
        .is_err());
}

#[test]
fn camera_inside_a_sphere_sees_its_inner_wall_and_near_clips() {
    let mut s = Scene::new();
    s.push(SharedShape::ball(0.5), Isometry3::identity(), 0)
        .unwrap();
    let c = cam(11, 11, 10.0);
    let (d, _) = draw(&s, &c);
    assert!((d[5 * 11 + 5] - 0.5).abs() < 1e-5);
    // A sphere wholly nearer than the near plane is not drawn.
    let mut s = Scene::new();
    s.push(
        SharedShape::ball(0.01),
        Isometry3::translation(0.0, 0.0, 0.03),
        0,
    )
    .unwrap();
    assert!(draw(&s, &c).0.iter().all(|&z| z == 0.0));
}

#[test]
fn hand_pixels_lie_on_their_labelled_links() {
    let m = HandModel::shadow_hand();
    let mut data = Data::new(&m);
    let q: Vec<f64> = (0..24)
        .map(|i| m.lower[i] + 0.4 * (m.upper[i] - m.lower[i]))
        .collect();
    m.forward(&q, &mut data);
    let mut hand = HandScene::new(&m);
    hand.update(&data);
    let c = Camera::from_gazebo(
        [0.0, -0.5, 0.35],
        [0.0, 0.0, 1.57],
        Intrinsics::teachnet(),
        0.05,
        3.0,
    )
    .unwrap();
    let (d, l) = draw(&hand.scene, &c);
    let mut checked = 0;
    for (i, (&z, &lab)) in d.iter().zip(&l).enumerate() {
        if z == 0.0 {
            continue;
        }
        let p = c.back_project((i % 640) as f64, (i / 640) as f64, z as f64);
        // Distance to the nearest shape of the labelled link.
        let dist = hand
            .scene
            .shapes
            .iter()
            .filter(|s| s.label == lab)
            .map(|s| {
                let local = to_parry_pose(&s.pose).inverse_transform_point(
                    parry3d::math::Vec3::new(p.x as f32, p.y as f32, p.z as f32),
                );
                s.shape.distance_to_local_point(local, false)
            })
            .fold(f32::MAX, f32::min);
        assert!(
            dist < 1e-3,
            "pixel {i} label {lab} ({}) is {dist} m off",
            m.links[lab as usize].name
        );
        checked += 1;
    }
    assert!(checked > 5000, "hand covers {checked} pixels");
}

#[test]
fn fingertip_moves_where_projection_predicts() {
    let m = HandModel::shadow_hand();
    let c = Camera::from_gazebo(
        [0.0, -0.5, 0.35],
        [0.0, 0.0, 1.57],
        Intrinsics::teachnet(),
        0.05,
        3.0,
    )
    .unwrap();
    let distal = m.link_index("ffdistal").unwrap();
    let j3 = m.dof_index("FFJ3").unwrap();
    let mut data = Data::new(&m);
    let mut hand = HandScene::new(&m);
    for flex in [0.0, 0.5, 1.0] {
        let mut q = vec![0.0; 24];
        q[j3] = flex;
        m.forward(&q, &mut data);
        hand.update(&data);
        // Point on the distal capsule's axis, 12 mm out: its pixel must show
        // ffdistal in front of it, by less than the capsule's reach (19 mm).
        let p = data.poses[distal] * Point3::new(0.0, 0.0, 0.012);
        let (u, v, z) = c.project(&p).unwrap();
        let (d, l) = draw(&hand.scene, &c);
        let i = v.round() as usize * 640 + u.round() as usize;
        assert_eq!(
            l[i], distal as i32,
            "flex {flex}: pixel ({u:.1},{v:.1}) shows {}",
            l[i]
        );
        assert!(
            (z - d[i] as f64) > 0.0 && z - (d[i] as f64) < 0.019,
            "flex {flex}: {} vs axis {z}",
            d[i]
        );
    }
}

#[test]
fn batch_matches_single_renders_and_crops_are_consistent() {
    let m = HandModel::shadow_hand();
    let k = Intrinsics::teachnet();
    let cams = [
        Camera::from_gazebo([0.0, -0.5, 0.35], [0.0, 0.0, 1.57], k, 0.05, 3.0).unwrap(),
        Camera::from_gazebo([0.35, -0.3, 0.65], [0.0, 0.52, 2.4], k, 0.05, 3.0).unwrap(),
    ];
    let mut qs = vec![0.0; 48];
    qs[24 + 3] = 1.2;
    let px = k.pixels();
    let mut d = vec![0.0; 4 * px];
    let mut l = vec![0; 4 * px];
    render_hand(&m, &qs, &cams, None, &mut d, Some(&mut l)).unwrap();
    let mut data = Data::new(&m);
    let mut hand = HandScene::new(&m);
    m.forward(&qs[24..], &mut data);
    hand.update(&data);
    let (single, _) = draw(&hand.scene, &cams[1]);
    assert_eq!(&d[3 * px..], &single[..]);
    // Bad batches are errors, not panics.
    assert!(render_hand(&m, &qs[..47], &cams, None, &mut d, None).is_err());
    let mut nan = qs.clone();
    nan[5] = f64::NAN;
    assert!(render_hand(&m, &nan, &cams, None, &mut d, None).is_err());
    assert!(render_hand(&m, &qs, &[], None, &mut d, None).is_err());
    let crop = CropSpec {
        centers: vec![Point3::new(0.0, 0.0, 0.3); 2],
        cube: 0.25,
        size: 100,
    };
    let mut dc = vec![0.0; 4 * 100 * 100];
    render_hand(&m, &qs, &cams, Some(&crop), &mut dc, None).unwrap();
    assert!(dc.iter().filter(|&&z| z > 0.0).count() > 4 * 1000);
    let behind = CropSpec {
        centers: vec![Point3::new(0.0, -0.6, 0.35); 2],
        cube: 0.25,
        size: 100,
    };
    assert!(render_hand(&m, &qs, &cams, Some(&behind), &mut dc, None).is_err());
}

#[test]
fn mesh_links_from_urdf_render() {
    let dir = std::env::temp_dir().join(format!("shadowmap-render-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A 2 cm cube mesh centred on its link origin, in an OBJ file.
    let mut obj = String::new();
    for i in 0..8 {
        let c = |b: usize| if i & b == 0 { -1.0 } else { 1.0 };
        obj.push_str(&format!("v {} {} {}\n", c(1), c(2), c(4)));
    }
    for f in [
        [1, 3, 2],
        [2, 3, 4],
        [5, 6, 7],
        [6, 8, 7],
        [1, 2, 5],
        [2, 6, 5],
        [3, 7, 4],
        [4, 7, 8],
        [1, 5, 3],
        [3, 5, 7],
        [2, 4, 6],
        [4, 8, 6],
    ] {
        obj.push_str(&format!("f {} {} {}\n", f[0], f[1], f[2]));
    }
    std::fs::write(dir.join("cube.obj"), obj).unwrap();
    let urdf = r#"<robot name="m"><link name="base"/>
      <link name="block"><visual><geometry><mesh filename="cube.obj" scale="0.01 0.01 0.01"/></geometry></visual></link>
      <joint name="j" type="revolute"><parent link="base"/><child link="block"/><origin xyz="0 0 0.5"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    std::fs::write(dir.join("m.urdf"), urdf).unwrap();
    let m = HandModel::from_urdf_file(&dir.join("m.urdf"), &Default::default()).unwrap();
    assert!(m.geometry_warnings.is_empty(), "{:?}", m.geometry_warnings);
    let c = cam(21, 21, 50.0);
    let mut d = vec![0.0; 441];
    let mut l = vec![0; 441];
    render_hand(&m, &[0.0], &[c], None, &mut d, Some(&mut l)).unwrap();
    assert!((d[10 * 21 + 10] - 0.49).abs() < 1e-5, "{}", d[10 * 21 + 10]);
    assert_eq!(l[10 * 21 + 10], m.link_index("block").unwrap() as i32);
    assert_eq!(d[0], 0.0);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn oversized_requests_are_refused_before_allocating() {
    let c = cam(8192, 8192, 500.0);
    // 2 poses x 9 views at 8192^2: 4.5 GiB of f32 depth.
    let e = output_size(2, &[c; 9], None, 4).unwrap_err().to_string();
    assert!(
        e.contains("9 views") && e.contains("at most 7 views"),
        "{e}"
    );
    let e = output_size(2, &[c; 4], None, 4).unwrap_err().to_string();
    assert!(
        e.contains("at most 1 configuration") && !e.contains("most 1 configurations"),
        "{e}"
    );
    assert!(output_size(1, &[c; 4], None, 4).is_ok());
    let e = output_size(1, &[c; 9], None, 8).unwrap_err().to_string();
    assert!(e.contains("at most 3 views"), "{e}");
    let small = cam(64, 48, 50.0);
    let e = output_size(1, &[small, c], None, 4)
        .unwrap_err()
        .to_string();
    assert!(e.contains("one resolution"), "{e}");
    assert!(output_size(1, &[], None, 4).is_err());
    // Crops: the size is checked before any camera or image exists.
    let centre = vec![Point3::new(0.0, 0.0, 0.3)];
    let e = CropSpec::new(centre.clone(), 0.25, 100_000)
        .unwrap_err()
        .to_string();
    assert!(e.contains("crop size") && e.contains("8192"), "{e}");
    assert!(CropSpec::new(centre.clone(), 0.0, 100).is_err());
    assert!(CropSpec::new(vec![Point3::new(0.0, 0.0, 1e39)], 0.25, 100).is_err());
    let crop = CropSpec::new(centre, 0.25, 4096).unwrap();
    assert_eq!(
        output_size(1, &[small; 9], Some(&crop), 4).unwrap(),
        (4096, 4096)
    );
    assert!(output_size(10, &[small; 9], Some(&crop), 4).is_err());
}

#[test]
fn shapes_out_of_f32_range_are_refused() {
    let mut s = Scene::new();
    let far = Isometry3::translation(1e39, 0.0, 0.0);
    assert!(s.push(SharedShape::ball(0.1), far, 0).is_err());
}
