use super::*;
use crate::model::HandModel;
use approx::assert_relative_eq;

fn setup() -> (HandModel, SelfCollision) {
    let m = HandModel::shadow_hand();
    let sc = SelfCollision::new(&m).unwrap();
    (m, sc)
}

fn has_pair(m: &HandModel, sc: &SelfCollision, a: &str, b: &str) -> bool {
    let (a, b) = (m.link_index(a).unwrap(), m.link_index(b).unwrap());
    (0..sc.pairs.len()).any(|p| {
        let (x, y) = sc.pair_links(p);
        (x, y) == (a, b) || (x, y) == (b, a)
    })
}

fn q_with(m: &HandModel, values: &[(&str, f64)]) -> Vec<f64> {
    let mut q = vec![0.0; m.dof()];
    m.clamp(&mut q);
    for (n, v) in values {
        q[m.dof_index(n).unwrap()] = *v;
    }
    q
}

#[test]
fn neighbours_are_exempt_and_crossing_pairs_are_checked() {
    let (m, sc) = setup();
    for (a, b) in [
        ("ffproximal", "ffmiddle"),
        ("palm", "ffproximal"),
        ("palm", "thproximal"),
    ] {
        assert!(!has_pair(&m, &sc, a, b), "{a}-{b} should be exempt");
    }
    for (a, b) in [
        ("palm", "thmiddle"),
        ("palm", "thdistal"),
        ("ffproximal", "mfproximal"),
        ("mfproximal", "rfproximal"),
        ("rfproximal", "lfproximal"),
        ("ffdistal", "thdistal"),
        ("ffmiddle", "thmiddle"),
        ("palm", "ffdistal"),
        ("thproximal", "thdistal"),
    ] {
        assert!(has_pair(&m, &sc, a, b), "{a}-{b} should be checked");
    }
}

#[test]
fn zero_pose_is_free_and_adducted_fingers_collide() {
    let (m, sc) = setup();
    let mut d = Data::new(&m);
    let mut ws = sc.workspace();
    let q0 = q_with(&m, &[]);
    assert!(sc.min_distance_at(&m, &q0, &mut d, &mut ws) > 0.0);
    let q = q_with(&m, &[("FFJ4", 0.349), ("MFJ4", -0.349)]);
    let dist = sc.min_distance_at(&m, &q, &mut d, &mut ws);
    assert!(
        dist < -0.002,
        "FF and MF crossed should penetrate, got {dist}"
    );
    let (_, pair) = sc.min_distance(&mut ws);
    let names = sc.pair_names(pair.unwrap());
    assert!(
        names.0.starts_with("ff") || names.1.starts_with("ff"),
        "{names:?}"
    );
}

// Thumb rotated towards the palm and its tip flexed into it.
const THUMB_IN: (f64, f64, f64, f64) = (0.5, 0.0, 0.69, 1.5);

#[test]
fn thumb_into_palm_collides() {
    let (m, sc) = setup();
    let mut d = Data::new(&m);
    let mut ws = sc.workspace();
    let q = q_with(
        &m,
        &[
            ("THJ5", THUMB_IN.0),
            ("THJ4", THUMB_IN.1),
            ("THJ2", THUMB_IN.2),
            ("THJ1", THUMB_IN.3),
        ],
    );
    m.forward(&q, &mut d);
    sc.pose(&d, &mut ws);
    let mut out = Vec::new();
    sc.distances(&ws, 0.0, |_| true, &mut out);
    let hits: Vec<_> = out.iter().map(|p| sc.pair_names(p.pair)).collect();
    assert!(!hits.is_empty(), "expected the thumb to hit something");
    assert!(
        hits.iter()
            .all(|(a, b)| a.starts_with("th") || b.starts_with("th")),
        "{hits:?}"
    );
    assert!(hits.contains(&("palm", "thdistal")), "{hits:?}");
}

/// Independent reference: dense samples along the capsule axis against the
/// exact point distance of the other shape (segment, box or cylinder).
fn brute(oa: &Object, pa: &object::Posed, ob: &Object, pb: &object::Posed) -> Option<f64> {
    use nalgebra::Point3;
    let Kind::Swept { a, b, radius } = &oa.kind else {
        return None;
    };
    let w = |p: &object::Posed, v: &Vector3<f64>| p.pose.transform_point(&Point3::from(*v)).coords;
    let (a0, a1) = (w(pa, a), w(pa, b));
    let n = 1000;
    let point_dist = |x: Vector3<f64>| -> Option<f64> {
        let l = pb.pose.inverse_transform_point(&Point3::from(x)).coords;
        match &ob.kind {
            Kind::Swept { a, b, radius } => {
                // Exact point-segment distance.
                let t =
                    ((l - a).dot(&(b - a)) / (b - a).norm_squared().max(1e-300)).clamp(0.0, 1.0);
                Some((l - (a + (b - a) * t)).norm() - radius)
            }
            Kind::Cuboid { half } => Some((l - l.sup(&-half).inf(half)).norm()),
            Kind::Cylinder {
                radius,
                half_length,
            } => {
                let rho = l.x.hypot(l.z);
                let dr = (rho - radius).max(0.0);
                let dy = (l.y.abs() - half_length).max(0.0);
                Some(dr.hypot(dy))
            }
            Kind::General => None,
        }
    };
    let steps = n;
    let mut best = f64::INFINITY;
    for i in 0..=steps {
        best = best.min(point_dist(a0 + (a1 - a0) * (i as f64 / steps as f64))?);
    }
    Some(best - radius)
}

#[test]
fn exact_distances_match_brute_force() {
    let (m, sc) = setup();
    let mut d = Data::new(&m);
    let mut ws = sc.workspace();
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut separated, mut boxes, mut overlaps) = (0, 0, 0);
    for _ in 0..12 {
        let q: Vec<f64> = (0..m.dof())
            .map(|i| m.lower[i] + rnd() * (m.upper[i] - m.lower[i]))
            .collect();
        m.forward(&q, &mut d);
        sc.pose(&d, &mut ws);
        for p in 0..sc.pairs.len() {
            let pr = sc.pairs[p];
            let (oa, ob) = (&sc.objects[pr.a], &sc.objects[pr.b]);
            let (pa, pb) = (&ws.posed[pr.a], &ws.posed[pr.b]);
            let fast = sc.pair_separation(p, &ws);
            let reference = brute(oa, pa, ob, pb).or_else(|| brute(ob, pb, oa, pa));
            if let Some(r) = reference.filter(|&r| r > 0.0 && r < 0.05) {
                assert_relative_eq!(fast.distance, r, epsilon = 2e-5);
                separated += 1;
                boxes += usize::from(!matches!(
                    (&oa.kind, &ob.kind),
                    (Kind::Swept { .. }, Kind::Swept { .. })
                ));
            }
            // Witness points are on the shapes and `distance` apart along the normal.
            assert_relative_eq!(
                fast.normal.dot(&(fast.point_b - fast.point_a)),
                fast.distance,
                epsilon = 1e-9
            );
            if let Some(r) = reference.filter(|_| fast.distance.abs() > 1e-4) {
                assert_eq!(fast.distance < 0.0, r < 0.0, "{:?}", sc.pair_names(p));
                overlaps += usize::from(fast.distance < 0.0);
            }
        }
    }
    assert!(
        separated > 300 && boxes > 10 && overlaps > 10,
        "{separated} {boxes} {overlaps}"
    );
}

fn check_gradient(m: &HandModel, sc: &SelfCollision, q: &[f64], la: &str, lb: &str) {
    let mut d = Data::new(m);
    let mut ws = sc.workspace();
    m.forward(q, &mut d);
    sc.pose(&d, &mut ws);
    let (a, b) = (m.link_index(la).unwrap(), m.link_index(lb).unwrap());
    let pair = (0..sc.pairs.len())
        .find(|&p| sc.pair_links(p) == (a, b))
        .unwrap();
    let s = sc.pair_separation(pair, &ws);
    let mut ja = vec![Vector3::zeros(); m.dof()];
    let mut jb = vec![Vector3::zeros(); m.dof()];
    m.point_jacobian(&d, a, &s.point_a, &mut ja);
    m.point_jacobian(&d, b, &s.point_b, &mut jb);
    let h = 1e-5;
    let mut at = |k: usize, dx: f64| {
        let mut qp = q.to_vec();
        qp[k] += dx;
        m.forward(&qp, &mut d);
        sc.pose(&d, &mut ws);
        sc.pair_separation(pair, &ws).distance
    };
    let mut moved = 0;
    for k in 0..m.dof() {
        let fd = (at(k, h) - at(k, -h)) / (2.0 * h);
        let analytic = s.normal.dot(&(jb[k] - ja[k]));
        assert_relative_eq!(fd, analytic, epsilon = 1e-6);
        moved += usize::from(analytic.abs() > 1e-3);
    }
    assert!(
        moved >= 2,
        "{la}-{lb}: gradient should involve several joints"
    );
}

#[test]
fn distance_gradients_match_finite_differences() {
    let (m, sc) = setup();
    let q = q_with(
        &m,
        &[
            ("FFJ4", 0.2),
            ("MFJ4", -0.1),
            ("FFJ3", 0.4),
            ("MFJ3", 0.7),
            ("MFJ2", 0.3),
        ],
    );
    check_gradient(&m, &sc, &q, "ffmiddle", "mfmiddle");
    // Capsule against the palm box, separated and penetrating.
    for j1 in [0.9, 1.5] {
        let q = q_with(&m, &[("THJ5", 0.5), ("THJ2", 0.69), ("THJ1", j1)]);
        check_gradient(&m, &sc, &q, "palm", "thdistal");
    }
}

#[test]
fn unknown_allowed_link_is_an_error() {
    let m = HandModel::shadow_hand();
    let opts = CollisionOptions {
        allowed: vec![("palm".into(), "nolink".into())],
        ..Default::default()
    };
    let err = SelfCollision::with_options(&m, &opts).err().unwrap();
    assert!(err.to_string().contains("nolink"));
}

#[test]
fn make_safe_separates_and_keeps_free_poses() {
    let (m, sc) = setup();
    let opts = SafetyOptions::default();
    let mut sw = sc.safety_workspace(&m);
    let mut q = vec![0.0; m.dof()];
    q[m.dof_index("FFJ4").unwrap()] = 0.349;
    q[m.dof_index("MFJ4").unwrap()] = -0.349;
    q[m.dof_index("THJ4").unwrap()] = 9.0; // out of limits: clamped
    let mut before = q.clone();
    m.clamp(&mut before);
    assert!(sc.make_safe(&m, &mut q, &opts, &mut sw));
    assert!(q
        .iter()
        .enumerate()
        .all(|(d, v)| v.is_finite() && *v >= m.lower[d] && *v <= m.upper[d]));
    let mut data = Data::new(&m);
    let mut cws = sc.workspace();
    assert!(sc.min_distance_at(&m, &q, &mut data, &mut cws) >= -0.0005);
    // Only the joints that had to move moved much.
    let moved = q
        .iter()
        .zip(&before)
        .filter(|(a, b)| (*a - *b).abs() > 0.05)
        .count();
    assert!(moved <= 4, "{q:?}");
    let mut free = vec![0.0; m.dof()];
    m.clamp(&mut free);
    let copy = free.clone();
    assert!(sc.make_safe(&m, &mut free, &opts, &mut sw));
    assert_eq!(free, copy);
    let bad = SafetyOptions {
        margin: -1.0,
        ..SafetyOptions::default()
    };
    assert!(bad.check().is_err());
}
