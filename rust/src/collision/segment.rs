//! Exact f64 closest points between segments (capsule and sphere fast path).
use nalgebra::Vector3;

/// Closest points `(c1, c2)` of segments `p1 q1` and `p2 q2` (either may be
/// degenerate: a point). Ericson, Real-Time Collision Detection, 5.1.9.
pub fn closest_points(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    const EPS: f64 = 1e-18;
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t) = if a <= EPS && e <= EPS {
        (0.0, 0.0)
    } else if a <= EPS {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPS * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    (p1 + d1 * s, p2 + d2 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn brute(p1: &Vector3<f64>, q1: &Vector3<f64>, p2: &Vector3<f64>, q2: &Vector3<f64>) -> f64 {
        let n = 400;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let a = p1 + (q1 - p1) * (i as f64 / n as f64);
            for j in 0..=n {
                let b = p2 + (q2 - p2) * (j as f64 / n as f64);
                best = best.min((a - b).norm());
            }
        }
        best
    }

    #[test]
    fn matches_brute_force() {
        let cases = [
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, 1.0, 0.0],
                [0.5, 2.0, 0.3],
            ),
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [2.0, 1.0, 0.0],
                [3.0, 1.0, 0.0],
            ),
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [1.0, 1.0, 0.0],
            ),
            (
                [0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0],
                [-1.0, 0.5, 0.0],
                [1.0, 0.5, 0.0],
            ),
            (
                [0.1, 0.2, 0.3],
                [0.4, -0.5, 0.9],
                [-0.3, 0.1, 0.2],
                [0.6, 0.2, -0.4],
            ),
        ];
        for (p1, q1, p2, q2) in cases {
            let [p1, q1, p2, q2] = [p1, q1, p2, q2].map(Vector3::from);
            let (c1, c2) = closest_points(&p1, &q1, &p2, &q2);
            let b = brute(&p1, &q1, &p2, &q2);
            assert!((c1 - c2).norm() <= b + 1e-12);
            assert_relative_eq!((c1 - c2).norm(), b, epsilon = 5e-3);
        }
    }
}
