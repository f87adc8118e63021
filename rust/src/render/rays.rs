//! Ray-shape crossings: exact closed forms for capsules and cylinders (the
//! hand's primitives; parry's capsule cast is robust but slow, its cylinder
//! cast iterative), parry's `RayCast` for everything else (meshes with a
//! [`super::RayMesh`] go through `meshes` instead).
use parry3d::query::Ray;
use parry3d::shape::{Capsule, Cylinder, Shape};

/// How one shape is ray cast; rays have unit directions.
pub enum Caster<'a> {
    Capsule(&'a Capsule),
    Cylinder(&'a Cylinder),
    Parry(&'a dyn Shape),
}

impl<'a> Caster<'a> {
    /// `outside`: every ray starts outside the shape, which the capsule
    /// closed form assumes (inside, parry finds the exit crossing).
    pub fn new(shape: &'a dyn Shape, outside: bool) -> Self {
        if let (Some(c), true) = (shape.as_capsule(), outside) {
            return Caster::Capsule(c);
        }
        match shape.as_cylinder() {
            Some(c) => Caster::Cylinder(c),
            None => Caster::Parry(shape),
        }
    }

    /// First surface crossing along `ray` within `max`.
    #[inline]
    pub fn cast(&self, ray: &Ray, max: f32) -> Option<f32> {
        match self {
            Caster::Capsule(c) => capsule_entry(c, ray).filter(|t| (0.0..=max).contains(t)),
            Caster::Cylinder(c) => cylinder_crossing(c, ray, max),
            Caster::Parry(s) => s.cast_local_ray(ray, max, false),
        }
    }
}

/// Where the line of `ray` enters the capsule, from an origin outside it.
/// Solved from the ray's closest approach to the capsule's centre, so that
/// f32 keeps its precision far from the origin (after I. Quilez).
pub fn capsule_entry(c: &Capsule, ray: &Ray) -> Option<f32> {
    let (a, b, r, d) = (c.segment.a, c.segment.b, c.radius, ray.dir);
    let t0 = d.dot((a + b) * 0.5 - ray.origin);
    let o = ray.origin + d * t0;
    let (ba, oa) = (b - a, o - a);
    let (baba, bard, baoa) = (ba.dot(ba), ba.dot(d), ba.dot(oa));
    let aa = baba - bard * bard;
    let sphere = |centre| {
        let oc = o - centre;
        let bb = d.dot(oc);
        let h = bb * bb - (oc.dot(oc) - r * r);
        (h >= 0.0).then(|| t0 - bb - h.sqrt())
    };
    if aa <= 1e-9 * baba {
        // Along the axis: the near cap is hit first.
        return sphere(if bard > 0.0 { a } else { b });
    }
    let bb = baba * d.dot(oa) - baoa * bard;
    let cc = baba * (oa.dot(oa) - r * r) - baoa * baoa;
    let h = bb * bb - aa * cc;
    if h < 0.0 {
        return None;
    }
    let t = (-bb - h.sqrt()) / aa;
    let y = baoa + t * bard;
    if y > 0.0 && y < baba {
        return Some(t0 + t);
    }
    sphere(if y <= 0.0 { a } else { b })
}

/// Exact first crossing of a cylinder (axis y, flat caps) within `max`,
/// from inside or outside.
pub fn cylinder_crossing(c: &Cylinder, ray: &Ray, max: f32) -> Option<f32> {
    // From the closest approach to the centre, for f32 precision (see above).
    let (d, r, h) = (ray.dir, c.radius, c.half_height);
    let t0 = -d.dot(ray.origin);
    let o = ray.origin + d * t0;
    let mut best = f32::INFINITY;
    let mut take = |t: f32| {
        let t = t0 + t;
        if (0.0..=max).contains(&t) && t < best {
            best = t;
        }
    };
    let a = d.x * d.x + d.z * d.z;
    if a > 1e-12 {
        let b = o.x * d.x + o.z * d.z;
        let cc = o.x * o.x + o.z * o.z - r * r;
        let disc = b * b - a * cc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            for t in [(-b - sq) / a, (-b + sq) / a] {
                if (o.y + t * d.y).abs() <= h {
                    take(t);
                }
            }
        }
    }
    if d.y.abs() > 1e-12 {
        for y in [-h, h] {
            let t = (y - o.y) / d.y;
            let (x, z) = (o.x + t * d.x, o.z + t * d.z);
            if x * x + z * z <= r * r {
                take(t);
            }
        }
    }
    best.is_finite().then_some(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::math::Vec3;
    use parry3d::query::{PointQuery, RayCast};

    /// A small deterministic generator, enough for test rays.
    fn lcg(state: &mut u64) -> f32 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 40) as f32) / (1u64 << 24) as f32 * 2.0 - 1.0
    }

    #[test]
    fn capsule_closed_form_agrees_with_parry() {
        let caps = [
            Capsule::new(Vec3::new(0.0, 0.0, -0.02), Vec3::new(0.0, 0.0, 0.02), 0.01),
            Capsule::new(
                Vec3::new(-0.01, 0.02, 0.0),
                Vec3::new(0.01, -0.01, 0.03),
                0.007,
            ),
        ];
        let mut s = 7u64;
        let (mut hits, mut misses) = (0, 0);
        for c in &caps {
            for _ in 0..20000 {
                let o = Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.6
                    + Vec3::new(0.0, 0.0, -0.7);
                let target = Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.04;
                let ray = Ray::new(o, (target - o).normalize());
                let ours = capsule_entry(c, &ray).filter(|t| *t >= 0.0);
                let theirs = c.cast_local_ray(&ray, f32::MAX, false);
                match (ours, theirs) {
                    (Some(a), Some(b)) => {
                        assert!((a - b).abs() < 2e-6, "{a} vs {b}");
                        hits += 1;
                    }
                    (None, None) => misses += 1,
                    // Grazing rays may round either way.
                    (Some(t), None) | (None, Some(t)) => {
                        let p = ray.origin + ray.dir * t;
                        let dist = c.segment.distance_to_local_point(p, true);
                        assert!(
                            (dist - c.radius).abs() < 1e-6,
                            "disagree at a non-grazing ray"
                        );
                    }
                }
            }
        }
        assert!(hits > 2000 && misses > 2000, "{hits} hits, {misses} misses");
        // Parallel to the axis, both ways.
        let c = &caps[0];
        let up = Ray::new(Vec3::new(0.005, 0.0, -0.5), Vec3::Z);
        assert!(
            (capsule_entry(c, &up).unwrap() - c.cast_local_ray(&up, 1.0, false).unwrap()).abs()
                < 1e-6
        );
        let down = Ray::new(Vec3::new(0.0, 0.0, 0.5), -Vec3::Z);
        assert!((capsule_entry(c, &down).unwrap() - 0.47).abs() < 1e-6);
    }

    #[test]
    fn cylinder_closed_form_is_the_first_crossing() {
        let c = Cylinder::new(0.03, 0.02);
        let inside = |p: Vec3| p.y.abs() < c.half_height && p.x.hypot(p.z) < c.radius;
        let mut s = 11u64;
        let mut hits = 0;
        for _ in 0..5000 {
            let o = Vec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.5;
            // Aimed inside the cylinder, so every ray crosses it.
            let target = Vec3::new(
                lcg(&mut s) * 0.014,
                lcg(&mut s) * 0.029,
                lcg(&mut s) * 0.014,
            );
            let ray = Ray::new(o, (target - o).normalize());
            let t = cylinder_crossing(&c, &ray, 10.0).expect("aimed inside");
            hits += 1;
            // On the surface, and outside just before it.
            let p = ray.origin + ray.dir * t;
            let on_side =
                (p.x.hypot(p.z) - c.radius).abs() < 1e-6 && p.y.abs() <= c.half_height + 1e-6;
            let on_cap =
                (p.y.abs() - c.half_height).abs() < 1e-6 && p.x.hypot(p.z) <= c.radius + 1e-6;
            assert!(on_side || on_cap, "{p:?}");
            assert!(inside(o) || !inside(ray.origin + ray.dir * (t - 1e-4)));
        }
        assert_eq!(hits, 5000);
        // From inside: the exit crossing.
        let ray = Ray::new(Vec3::ZERO, Vec3::X);
        assert!((cylinder_crossing(&c, &ray, 1.0).unwrap() - 0.02).abs() < 1e-7);
    }
}
