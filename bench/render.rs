//! Mesh crop timing in the core, one thread: `SHADOWMAP_PROF=/tmp/prof cargo bench --bench render`.
use std::hint::black_box;
use std::time::Instant;

use nalgebra::Point3;
use shadowmap::render::{render_with, Camera, HandScene, Intrinsics, Workspace};
use shadowmap::{Data, HandModel, LoadOptions};

fn nums(path: &str) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
        .collect()
}

fn main() {
    let dir = std::env::var("SHADOWMAP_PROF").unwrap_or("/tmp/prof".into());
    let model = HandModel::from_urdf_file(
        format!("{dir}/mesh_hand.urdf").as_ref(),
        &LoadOptions::default(),
    )
    .unwrap();
    let poses = nums(&format!("{dir}/poses.txt"));
    let views = nums(&format!("{dir}/views.txt"));
    let (near, far) = Intrinsics::TEACHNET_CLIP;
    let cams: Vec<Camera> = views
        .iter()
        .map(|v| {
            Camera::from_gazebo(
                [v[0], v[1], v[2]],
                [v[3], v[4], v[5]],
                Intrinsics::teachnet(),
                near,
                far,
            )
            .unwrap()
        })
        .collect();
    let dof = model.dof();
    let mut data = Data::new(&model);
    let mut hand = HandScene::new(&model);
    let mut ws = Workspace::default();
    let mut depth = vec![0f32; 100 * 100];
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut sum = 0.0f64;
    let rounds: usize = std::env::var("ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let mut best = f64::INFINITY;
    for round in 0..rounds {
        let t = Instant::now();
        let mut images = 0;
        for _ in 0..reps {
            for p in &poses {
                model.forward(&p[..dof], &mut data);
                hand.update(&data);
                let c = Point3::new(p[dof], p[dof + 1], p[dof + 2]);
                for cam in &cams {
                    let crop = cam.crop(&c, 0.25, 100).unwrap();
                    render_with(&mut ws, &hand.scene, &crop, &mut depth, None).unwrap();
                    sum += black_box(&depth).iter().map(|&d| d as f64).sum::<f64>();
                    images += 1;
                }
            }
        }
        let per = t.elapsed().as_secs_f64() / images as f64;
        best = best.min(per);
        println!(
            "round {round}: mesh 100x100 crop {:.1} us per image ({images} images)",
            per * 1e6
        );
    }
    println!("best {:.1} us per image; checksum {sum:.6}", best * 1e6);
}
