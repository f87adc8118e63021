use super::*;
use crate::kinematics::Data;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};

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

fn engine(opts: RetargetOptions) -> Engine {
    let model = Arc::new(HandModel::shadow_hand());
    let sc = Arc::new(SelfCollision::new(&model).unwrap());
    Engine::new(model, sc, opts).unwrap()
}

/// A random configuration of the engine's variables, clear of collision by 1 mm.
fn random_config(e: &Engine, rng: &mut Rng) -> Vec<f64> {
    let m = &e.model;
    let mut data = Data::new(m);
    let mut cws = e.collision.workspace();
    loop {
        let mut q = e.base.clone();
        for v in &e.problem.vars {
            q[v.dof] = v.lo + rng.uniform() * (v.hi - v.lo);
            for &(d, r) in &v.tied {
                q[d] = r * q[v.dof];
            }
        }
        if e.collision.min_distance_at(m, &q, &mut data, &mut cws) > 0.001 {
            return q;
        }
    }
}

/// Root-frame targets of the engine's goals, from FK.
fn fk_targets(e: &Engine, q: &[f64]) -> Vec<Vector3<f64>> {
    let mut data = Data::new(&e.model);
    e.model.forward(q, &mut data);
    e.problem
        .goals
        .iter()
        .map(|g| {
            let pose = data.poses[g.link];
            match g.kind {
                GoalKind::Position => pose.translation.vector,
                GoalKind::Direction { axis, .. } => pose.rotation * axis,
            }
        })
        .collect()
}

fn tip_errors(e: &Engine, a: &[f64], b: &[f64]) -> Vec<f64> {
    let m = &e.model;
    let (mut da, mut db) = (Data::new(m), Data::new(m));
    m.forward(a, &mut da);
    m.forward(b, &mut db);
    crate::spec::FINGERS
        .iter()
        .map(|f| {
            let l = m.link_index(&format!("{f}tip")).unwrap();
            (da.poses[l].translation.vector - db.poses[l].translation.vector).norm()
        })
        .collect()
}

fn within_limits(e: &Engine, q: &[f64]) -> bool {
    q.iter()
        .enumerate()
        .all(|(d, v)| v.is_finite() && *v >= e.model.lower[d] && *v <= e.model.upper[d])
}

fn stats(v: &[f64]) -> (f64, f64) {
    (
        v.iter().sum::<f64>() / v.len() as f64,
        v.iter().cloned().fold(0.0, f64::max),
    )
}

#[test]
fn cold_round_trip_on_reachable_targets() {
    let e = engine(RetargetOptions::default());
    let mut rng = Rng(11);
    let mut errs = Vec::new();
    let mut q = vec![0.0; e.model.dof()];
    for _ in 0..60 {
        let truth = random_config(&e, &mut rng);
        let mut st = e.state();
        let d = e.run(&e.problem, &fk_targets(&e, &truth), &mut st, &mut q);
        assert!(within_limits(&e, &q) && d.collision_free, "{d:?}");
        errs.extend(tip_errors(&e, &q, &truth));
    }
    let (mean, max) = stats(&errs);
    assert!(
        mean < 0.0005 && max < 0.002,
        "cold tip error mean {mean}, max {max}"
    );
}

#[test]
fn warm_trajectory_tracks_closely() {
    let e = engine(RetargetOptions::default());
    let mut rng = Rng(5);
    let mut st = e.state();
    let mut q = vec![0.0; e.model.dof()];
    let mut errs = Vec::new();
    let mut a = random_config(&e, &mut rng);
    for _ in 0..4 {
        let b = random_config(&e, &mut rng);
        for k in 0..60 {
            let t = k as f64 / 60.0;
            let truth: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + (y - x) * t).collect();
            let mut data = Data::new(&e.model);
            let mut cws = e.collision.workspace();
            let free = e
                .collision
                .min_distance_at(&e.model, &truth, &mut data, &mut cws)
                > 0.0;
            let d = e.run(&e.problem, &fk_targets(&e, &truth), &mut st, &mut q);
            assert!(within_limits(&e, &q) && d.collision_free);
            if free {
                errs.extend(tip_errors(&e, &q, &truth));
            }
        }
        a = b;
    }
    let (mean, max) = stats(&errs);
    assert!(mean < 0.0001, "warm tip error mean {mean}, max {max}");
}

/// Robot keypoints in a rotated, translated camera frame, in mm.
fn camera_keypoints(e: &Engine, q: &[f64], cam: &Isometry3<f64>) -> [[f64; 3]; 21] {
    let mut data = Data::new(&e.model);
    e.model.forward(q, &mut data);
    let kp = mapping::robot_keypoints(&e.model, e.palm, &data).unwrap();
    kp.map(|p| {
        let c = cam.transform_point(&Point3::from(p));
        [c.x, c.y, c.z]
    })
}

#[test]
fn robot_keypoints_retarget_to_the_same_pose() {
    let e = engine(RetargetOptions::default());
    let mut rng = Rng(3);
    let cam = Isometry3::from_parts(
        Translation3::new(30.0, -20.0, 550.0),
        UnitQuaternion::from_euler_angles(2.5, -0.4, 0.9),
    );
    let mut q = vec![0.0; e.model.dof()];
    let mut st = e.state();
    for _ in 0..20 {
        let truth = random_config(&e, &mut rng);
        st.previous = None;
        let d = e
            .retarget(&camera_keypoints(&e, &truth, &cam), &mut st, &mut q)
            .unwrap();
        assert!(d.collision_free && within_limits(&e, &q));
        let (_, max) = stats(&tip_errors(&e, &q, &truth));
        assert!(max < 0.002, "tip error {max}");
        let jmax = q
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(jmax < 0.05, "joint error {jmax}: {q:?} vs {truth:?}");
    }
}

#[test]
fn thumb_side_maps_to_robot_plus_x() {
    // A mirrored (left) hand read without `mirror` puts the thumb on the
    // wrong side: its retarget is far worse than with `mirror`.
    let e = engine(RetargetOptions::default());
    let mut rng = Rng(9);
    let truth = random_config(&e, &mut rng);
    let cam = Isometry3::translation(0.0, 0.0, 500.0);
    let right = camera_keypoints(&e, &truth, &cam);
    let left = right.map(|p| [-p[0], p[1], p[2]]);
    let mut q = vec![0.0; e.model.dof()];
    let mut st = e.state();
    e.retarget(&left, &mut st, &mut q).unwrap();
    let wrong = stats(&tip_errors(&e, &q, &truth)).1;
    let em = engine(RetargetOptions {
        mirror: true,
        ..Default::default()
    });
    let mut st = em.state();
    em.retarget(&left, &mut st, &mut q).unwrap();
    let mirrored = stats(&tip_errors(&em, &q, &truth)).1;
    assert!(
        mirrored < 0.002 && wrong > 0.01,
        "mirrored {mirrored}, unmirrored {wrong}"
    );
}

#[test]
fn colliding_goals_come_out_separated() {
    let e = engine(RetargetOptions::default());
    let m = &e.model;
    // Index and middle crossed (FFJ4 towards MF, MFJ4 towards FF), thumb into the palm.
    let mut q = e.base.clone();
    for (n, v) in [
        ("FFJ4", 0.349),
        ("MFJ4", -0.349),
        ("FFJ3", 0.3),
        ("MFJ3", 0.3),
        ("THJ5", 0.5),
        ("THJ2", 0.69),
    ] {
        q[m.dof_index(n).unwrap()] = v;
    }
    let mut data = Data::new(m);
    let mut cws = e.collision.workspace();
    assert!(e.collision.min_distance_at(m, &q, &mut data, &mut cws) < -0.003);
    let mut out = vec![0.0; m.dof()];
    let mut st = e.state();
    let d = e.run(&e.problem, &fk_targets(&e, &q), &mut st, &mut out);
    assert!(d.collision_free && d.min_distance > -0.0005, "{d:?}");
    assert!(within_limits(&e, &out));
    // Without the collision term the same goals are reached into collision.
    let mut opts = RetargetOptions::default();
    opts.solver.collision = false;
    let e2 = engine(opts);
    let mut st = e2.state();
    let d2 = e2.run(&e2.problem, &fk_targets(&e2, &q), &mut st, &mut out);
    assert!(!d2.collision_free, "{d2:?}");
}

#[test]
fn bad_keypoints_are_named() {
    let e = engine(RetargetOptions::default());
    let mut rng = Rng(1);
    let truth = random_config(&e, &mut rng);
    let good = camera_keypoints(&e, &truth, &Isometry3::translation(0.0, 0.0, 500.0));
    let mut st = e.state();
    let mut q = vec![0.0; e.model.dof()];
    let err = |kp: [[f64; 3]; 21], st: &mut State, q: &mut [f64]| {
        e.retarget(&kp, st, q).unwrap_err().to_string()
    };
    let mut nan = good;
    nan[11][2] = f64::NAN;
    assert!(err(nan, &mut st, &mut q).contains("keypoint 11 (ITIP)"));
    let metres = good.map(|p| p.map(|v| v * 1e-3));
    assert!(err(metres, &mut st, &mut q).contains("metres"));
    let mut flat = good;
    flat[4] = flat[3];
    assert!(err(flat, &mut st, &mut q).contains("degenerate"));
    let mut bone = good;
    bone[10] = bone[9];
    assert!(err(bone, &mut st, &mut q).contains("IPIP-IDIP"));
    // A failed frame leaves the warm start alone; a batch names the frame.
    assert!(st.previous.is_none());
    let frames = vec![good, good, bone];
    let mut out = vec![0.0; 3 * e.model.dof()];
    let mut diags = vec![Diagnostics::default(); 3];
    let mut res = vec![0.0; 3 * e.goal_names().len()];
    let msg = e
        .retarget_batch(&frames, None, &mut out, &mut diags, &mut res)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("frame 2"), "{msg}");
}

#[test]
fn negative_solver_options_are_refused_by_name() {
    let model = Arc::new(HandModel::shadow_hand());
    let sc = Arc::new(SelfCollision::new(&model).unwrap());
    for name in [
        "collision_margin",
        "collision_weight",
        "penetration_tolerance",
        "restart_threshold",
        "smoothness",
    ] {
        let mut o = RetargetOptions::default();
        let s = &mut o.solver;
        *match name {
            "collision_margin" => &mut s.collision_margin,
            "collision_weight" => &mut s.collision_weight,
            "penetration_tolerance" => &mut s.penetration_tolerance,
            "restart_threshold" => &mut s.restart_threshold,
            _ => &mut s.smoothness,
        } = -1e-3;
        let e = Engine::new(model.clone(), sc.clone(), o).err().unwrap();
        assert!(
            e.to_string()
                .contains(&format!("option {name} must be >= 0")),
            "{e}"
        );
    }
}

#[test]
fn batches_are_deterministic_whatever_the_threads() {
    let e = engine(RetargetOptions::default());
    let mut rng = Rng(21);
    let cam = Isometry3::translation(10.0, 0.0, 450.0);
    let frames: Vec<_> = (0..40)
        .map(|_| camera_keypoints(&e, &random_config(&e, &mut rng), &cam))
        .collect();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut out = vec![0.0; frames.len() * e.model.dof()];
        let mut diags = vec![Diagnostics::default(); frames.len()];
        let mut res = vec![0.0; frames.len() * e.goal_names().len()];
        pool.install(|| e.retarget_chunked(&frames, None, &mut out, &mut diags, &mut res, 8))
            .unwrap();
        out
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn distal_modes() {
    let m = HandModel::shadow_hand();
    for (mode, check) in [(Distal::Coupled, true), (Distal::Free, false)] {
        let e = engine(RetargetOptions {
            distal: mode,
            ..Default::default()
        });
        let mut rng = Rng(4);
        let mut st = e.state();
        let mut q = vec![0.0; m.dof()];
        for _ in 0..10 {
            let truth = random_config(&e, &mut rng);
            st.previous = None;
            let kp = camera_keypoints(&e, &truth, &Isometry3::translation(0.0, 0.0, 500.0));
            let d = e.retarget(&kp, &mut st, &mut q).unwrap();
            assert!(d.collision_free && within_limits(&e, &q));
            assert!(stats(&tip_errors(&e, &q, &truth)).1 < 0.002);
            if check {
                for f in ["FF", "MF", "RF", "LF"] {
                    let (j1, j2) = (
                        m.dof_index(&format!("{f}J1")).unwrap(),
                        m.dof_index(&format!("{f}J2")).unwrap(),
                    );
                    assert!((q[j1] - q[j2]).abs() < 1e-12 && q[j1] <= q[j2] + 1e-12);
                }
            }
        }
    }
}

#[test]
fn distal_modes_are_listed_in_enum_order() {
    for d in [Distal::Fixed, Distal::Coupled, Distal::Free] {
        let (name, roles) = crate::spec::DISTAL_MODES[d as usize];
        assert_eq!(name, format!("{d:?}").to_lowercase());
        assert_eq!(d.roles(), roles);
    }
}

#[test]
fn a_repeated_frame_costs_no_iterations_and_keeps_its_answer() {
    let e = engine(RetargetOptions::default());
    let mut rng = Rng(11);
    let (a, b) = (random_config(&e, &mut rng), random_config(&e, &mut rng));
    let (ta, tb) = (fk_targets(&e, &a), fk_targets(&e, &b));
    let mut st = e.state();
    let (mut q1, mut q2) = (vec![0.0; e.model.dof()], vec![0.0; e.model.dof()]);
    let d1 = e.run(&e.problem, &ta, &mut st, &mut q1);
    let d2 = e.run(&e.problem, &ta, &mut st, &mut q2);
    assert_eq!(q1, q2);
    assert_eq!(d2.iterations, 0, "{d2:?}");
    assert_eq!(d1.min_distance, d2.min_distance);
    // A new frame is checked afresh, not handed the repeated frame's check.
    let d3 = e.run(&e.problem, &tb, &mut st, &mut q2);
    let mut data = Data::new(&e.model);
    let mut cws = e.collision.workspace();
    let fresh = e
        .collision
        .min_distance_at(&e.model, &q2, &mut data, &mut cws);
    assert_eq!(d3.min_distance, fresh);
    assert!(d3.iterations > 0);
}
