//! Retargeting speed and accuracy: `cargo bench --bench retarget`.
//! Input: the robot's own keypoints (BigHand order, mm) in a tilted camera
//! frame, from random collision-free poses; fingertip error is measured
//! against those poses, so every timing comes with its accuracy.
use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use shadowmap::collision::SelfCollision;
use shadowmap::retarget::{
    mapping::robot_keypoints, Diagnostics, Distal, Engine, GoalSpec, RetargetOptions,
};
use shadowmap::{Data, HandModel};

struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

struct Frames {
    truth: Vec<Vec<f64>>,
    keypoints: Vec<[[f64; 3]; 21]>,
    /// Whether the true pose is itself collision-free (reachable as asked).
    free: Vec<bool>,
}

fn random_free(e: &Engine, rng: &mut Rng, data: &mut Data) -> Vec<f64> {
    let mut ws = e.collision.workspace();
    loop {
        let mut q = e.base().to_vec();
        for v in &e.problem().vars {
            q[v.dof] = v.lo + rng.uniform() * (v.hi - v.lo);
            for &(d, r) in &v.tied {
                q[d] = r * q[v.dof];
            }
        }
        if e.collision.min_distance_at(&e.model, &q, data, &mut ws) > 0.001 {
            return q;
        }
    }
}

/// `keys` random poses, `per` frames between each (linear in joint space).
fn frames(e: &Engine, keys: usize, per: usize, seed: u64) -> Frames {
    let mut rng = Rng(seed);
    let mut data = Data::new(&e.model);
    let mut ws = e.collision.workspace();
    let cam = Isometry3::from_parts(
        Translation3::new(20.0, -35.0, 520.0),
        UnitQuaternion::from_euler_angles(2.6, -0.3, 0.7),
    );
    let keys: Vec<Vec<f64>> = (0..keys)
        .map(|_| random_free(e, &mut rng, &mut data))
        .collect();
    let mut f = Frames {
        truth: Vec::new(),
        keypoints: Vec::new(),
        free: Vec::new(),
    };
    for w in keys.windows(2) {
        for k in 0..per {
            let t = k as f64 / per as f64;
            let q: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + (b - a) * t)
                .collect();
            f.free.push(
                e.collision
                    .min_distance_at(&e.model, &q, &mut data, &mut ws)
                    >= 0.0,
            );
            let kp = robot_keypoints(&e.model, e.palm, &data).unwrap();
            f.keypoints.push(kp.map(|p| {
                let c = cam.transform_point(&Point3::from(p));
                [c.x, c.y, c.z]
            }));
            f.truth.push(q);
        }
    }
    f
}

/// Fingertip error (mean, max in mm; frames counted) over the frames whose
/// true pose is collision-free (`free`) or over those that collide.
fn tip_errors(e: &Engine, f: &Frames, out: &[f64], free: bool) -> (f64, f64, usize) {
    let m = &e.model;
    let tips: Vec<usize> = ["fftip", "mftip", "rftip", "lftip", "thtip"]
        .iter()
        .map(|n| m.link_index(n).unwrap())
        .collect();
    let (mut da, mut db) = (Data::new(m), Data::new(m));
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0);
    for (i, q) in out.chunks(m.dof()).enumerate() {
        if f.free[i] != free {
            continue;
        }
        m.forward(q, &mut da);
        m.forward(&f.truth[i], &mut db);
        for &t in &tips {
            let err = (da.poses[t].translation.vector - db.poses[t].translation.vector).norm();
            sum += err;
            max = max.max(err);
            n += 1;
        }
    }
    (sum / n as f64 * 1e3, max * 1e3, n / tips.len())
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn sequential(e: &Engine, f: &Frames, warm: bool, label: &str) {
    let n = f.keypoints.len();
    let dof = e.model.dof();
    let mut st = e.state();
    let mut out = vec![0.0; n * dof];
    let mut times = Vec::with_capacity(n);
    let (mut collided, mut flagged, mut iterations) = (0, 0, 0);
    for i in 0..n {
        if !warm {
            st.previous = None;
        }
        let t = Instant::now();
        let d = e
            .retarget(&f.keypoints[i], &mut st, &mut out[i * dof..(i + 1) * dof])
            .unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e6);
        collided += usize::from(!f.free[i]);
        flagged += usize::from(!d.collision_free);
        iterations += d.iterations;
        if std::env::var_os("RETARGET_DEBUG").is_some() && !f.free[i] {
            eprintln!(
                "collide frame {i}: {:.1} us, {} iterations, min d {:.5}",
                times[i], d.iterations, d.min_distance
            );
        }
    }
    let (mean, max, counted) = tip_errors(e, f, &out, true);
    let contact = match tip_errors(e, f, &out, false) {
        (_, _, 0) => String::new(),
        (m, x, _) => format!(": there {m:.3} mm mean, {x:.2} mm max"),
    };
    let (med, p95) = (percentile(&mut times, 0.5), percentile(&mut times, 0.95));
    println!(
        "{label}: {n} frames, one core: median {med:.1} us, p95 {p95:.1} us per frame; \
         fingertip error mean {mean:.4} mm, max {max:.3} mm over {counted} frames whose true pose is \
         collision-free ({collided} true poses collide{contact}; \
         {flagged} outputs flagged not collision-free); {:.1} LM iterations per frame",
        iterations as f64 / n as f64
    );
}

fn batch(e: &Engine, f: &Frames, threads: usize) {
    let n = f.keypoints.len();
    let mut out = vec![0.0; n * e.model.dof()];
    let mut diags = vec![Diagnostics::default(); n];
    let mut res = vec![0.0; n * e.goal_names().len()];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let t = Instant::now();
    pool.install(|| e.retarget_batch(&f.keypoints, None, &mut out, &mut diags, &mut res))
        .unwrap();
    let secs = t.elapsed().as_secs_f64();
    let (mean, max, _) = tip_errors(e, f, &out, true);
    let flagged = diags.iter().filter(|d| !d.collision_free).count();
    println!(
        "batch: {n} frames (smooth trajectory), {threads} threads: {:.0} frames/s; \
         fingertip error mean {mean:.4} mm, max {max:.3} mm; {flagged} flagged",
        n as f64 / secs
    );
}

/// The core's part of `Retargeter.solve`'s floor (bench/bench_retarget.py):
/// ten point goals (tips, middles), the same palm-frame targets every call.
fn floor(collision: bool) {
    let mut opts = RetargetOptions {
        distal: Distal::Free,
        ..RetargetOptions::default()
    };
    opts.solver.collision = collision;
    let model = Arc::new(HandModel::shadow_hand());
    let sc = Arc::new(SelfCollision::new(&model).unwrap());
    let e = Engine::new(model, sc, opts).unwrap();
    let f = frames(&e, 2, 1, 5);
    let links: Vec<String> = ["tip", "middle"]
        .iter()
        .flat_map(|k| ["ff", "mf", "rf", "lf", "th"].map(|f| format!("{f}{k}")))
        .collect();
    let specs: Vec<GoalSpec> = links
        .iter()
        .map(|l| GoalSpec {
            link: l.clone(),
            direction: false,
            weight: 1.0,
        })
        .collect();
    let set = e.goal_set(&specs).unwrap();
    let mut data = Data::new(&e.model);
    e.model.forward(&f.truth[0], &mut data);
    let inv = data.poses[e.palm].inverse();
    let targets: Vec<f64> = links
        .iter()
        .flat_map(|l| {
            let p = data.poses[e.model.link_index(l).unwrap()]
                .translation
                .vector;
            let v = inv.transform_point(&Point3::from(p));
            [v.x, v.y, v.z]
        })
        .collect();
    let mut st = e.state();
    let mut q = vec![0.0; e.model.dof()];
    e.solve_set(&set, &targets, false, &mut st, &mut q).unwrap();
    let mut times = Vec::with_capacity(5000);
    let mut iterations = 0;
    for _ in 0..5000 {
        let t = Instant::now();
        let d = e.solve_set(&set, &targets, false, &mut st, &mut q).unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e6);
        iterations += d.iterations;
    }
    let (med, p99) = (percentile(&mut times, 0.5), percentile(&mut times, 0.99));
    println!(
        "floor, collision {}: solve_set, same ten targets each call, one core: \
         median {med:.2} us, p99 {p99:.2} us; {:.1} iterations per call",
        if collision { "on" } else { "off" },
        iterations as f64 / 5000.0
    );
}

/// Arguments pick parts (`floor`, `warm`, `cold`, `batch`; default all);
/// `no-collision` turns the collision handling off for comparison.
fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let part = |p: &str| args.iter().all(|a| a == "no-collision") || args.iter().any(|a| a == p);
    if part("floor") {
        floor(false);
        floor(true);
    }
    let mut opts = RetargetOptions::default();
    opts.solver.collision = !args.iter().any(|a| a == "no-collision");
    println!(
        "collision handling {}",
        if opts.solver.collision { "on" } else { "off" }
    );
    let model = Arc::new(HandModel::shadow_hand());
    let sc = Arc::new(SelfCollision::new(&model).unwrap());
    let e = Engine::new(model, sc, opts).unwrap();
    if part("warm") {
        // 60 Hz, a new random pose every half second.
        let smooth = frames(&e, 101, 30, 1);
        sequential(&e, &smooth, true, "warm, 60 Hz trajectory");
    }
    if part("cold") {
        let random = frames(&e, 2001, 1, 2);
        sequential(&e, &random, false, "cold, random poses");
    }
    if part("batch") {
        let big = frames(&e, 3335, 30, 3);
        batch(&e, &big, 2);
    }
}
