//! Mesh-hand 100x100 crops in the core, one thread (what `bench_render.py`'s
//! Open3D row times through Python): 16 poses x the nine TeachNet views.
//!
//!     python bench/mesh_hand.py --mesh-dir DIR --out /tmp/mesh_hand.urdf
//!     SHADOWMAP_MESH_URDF=/tmp/mesh_hand.urdf cargo bench --bench render
//!
//! Skipped without `SHADOWMAP_MESH_URDF`. `ROUNDS` (default 5) rounds over
//! the set; the best is the figure.
use std::hint::black_box;
use std::time::Instant;

use nalgebra::Point3;
use shadowmap::render::{
    render_with, Camera, HandScene, Intrinsics, Workspace, TEACHNET_VIEWS_JSON,
};
use shadowmap::spec::{shadow_keypoints, CROP_CUBE_MM, CROP_SIZE};
use shadowmap::{Data, HandModel, LoadOptions};

/// The nine views' Gazebo (xyz, rpy), read from the camera file.
fn views() -> Vec<([f64; 3], [f64; 3])> {
    let nums = |s: &str| -> [f64; 3] {
        let list = &s[s.find('[').unwrap() + 1..s.find(']').unwrap()];
        let v: Vec<f64> = list.split(',').map(|x| x.trim().parse().unwrap()).collect();
        [v[0], v[1], v[2]]
    };
    TEACHNET_VIEWS_JSON
        .split("\"gazebo\"")
        .skip(1)
        .map(|s| {
            let (xyz, rpy) = (s.find("\"xyz\"").unwrap(), s.find("\"rpy\"").unwrap());
            (nums(&s[xyz..]), nums(&s[rpy..]))
        })
        .collect()
}

fn main() {
    let Ok(urdf) = std::env::var("SHADOWMAP_MESH_URDF") else {
        println!("skipped: set SHADOWMAP_MESH_URDF (see the file's header)");
        return;
    };
    let model = HandModel::from_urdf_file(urdf.as_ref(), &LoadOptions::default()).unwrap();
    let (near, far) = Intrinsics::TEACHNET_CLIP;
    let cams: Vec<Camera> = views()
        .into_iter()
        .map(|(xyz, rpy)| Camera::from_gazebo(xyz, rpy, Intrinsics::teachnet(), near, far).unwrap())
        .collect();
    assert_eq!(cams.len(), 9);
    // 16 poses spread within the limits; each crop centred on the palm and
    // the 20 keypoints' mean (`render.hand_center`).
    let dof = model.dof();
    let mut data = Data::new(&model);
    let mut centre_links = vec![model.link_index("palm").unwrap()];
    for (_, link) in shadow_keypoints() {
        centre_links.push(model.link_index(&link).unwrap());
    }
    let poses: Vec<(Vec<f64>, Point3<f64>)> = (0..16)
        .map(|i| {
            let q: Vec<f64> = (0..dof)
                .map(|j| {
                    let t = ((i * dof + j) as f64 * 0.618_033_988_75).fract();
                    model.lower[j] + t * (model.upper[j] - model.lower[j])
                })
                .collect();
            model.forward(&q, &mut data);
            let sum = centre_links.iter().fold(Point3::origin(), |s, &l| {
                s + data.poses[l].translation.vector
            });
            (q, sum / centre_links.len() as f64)
        })
        .collect();
    let mut hand = HandScene::new(&model);
    let mut ws = Workspace::default();
    let mut depth = vec![0f32; CROP_SIZE * CROP_SIZE];
    let rounds: usize = std::env::var("ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let (mut best, mut sum) = (f64::INFINITY, 0.0);
    for round in 0..rounds {
        let t = Instant::now();
        for (q, centre) in &poses {
            model.forward(q, &mut data);
            hand.update(&data);
            for cam in &cams {
                let crop = cam.crop(centre, CROP_CUBE_MM / 1000.0, CROP_SIZE).unwrap();
                render_with(&mut ws, &hand.scene, &crop, &mut depth, None).unwrap();
                sum += black_box(&depth).iter().map(|&d| f64::from(d)).sum::<f64>();
            }
        }
        let per = t.elapsed().as_secs_f64() / (poses.len() * cams.len()) as f64;
        best = best.min(per);
        println!(
            "round {round}: {:.1} us per mesh-hand 100x100 crop",
            per * 1e6
        );
    }
    println!(
        "best {:.1} us per crop, one thread ({} images a round; depth sum {:.3})",
        best * 1e6,
        poses.len() * cams.len(),
        sum / rounds as f64
    );
}
