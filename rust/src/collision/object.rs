//! One collision shape of one link, with the signed distance between two.
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::math::Vec3;
use parry3d::query;
use parry3d::shape::SharedShape;

use crate::model::geometry::to_parry_pose;
use crate::model::{LinkShape, Primitive};

/// How two objects are measured: capsules and spheres exactly in f64,
/// everything else through parry (f32, GJK/EPA).
#[derive(Clone, Debug)]
pub enum Kind {
    /// Segment `a b` (shape frame) swept by `radius`; a sphere has `a == b`.
    Swept {
        a: Vector3<f64>,
        b: Vector3<f64>,
        radius: f64,
    },
    /// Box with these half extents (centred in the shape frame).
    Cuboid {
        half: Vector3<f64>,
    },
    /// Cylinder along the shape frame's y axis (parry's convention, which
    /// `LinkShape::origin` already accounts for).
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    General,
}

#[derive(Clone)]
pub struct Object {
    pub link: usize,
    /// Shape frame in the link frame.
    pub origin: Isometry3<f64>,
    pub kind: Kind,
    pub shape: SharedShape,
    /// Bounding sphere in the shape frame.
    pub centre: Vector3<f64>,
    pub radius: f64,
}

impl Object {
    pub fn new(link: usize, s: &LinkShape) -> Self {
        let bs = s.shape.compute_local_bounding_sphere();
        let c = bs.center();
        let (kind, centre, radius) = match s.primitive {
            Primitive::Capsule {
                radius,
                half_length,
            } => (
                Kind::Swept {
                    a: Vector3::new(0.0, 0.0, -half_length),
                    b: Vector3::new(0.0, 0.0, half_length),
                    radius,
                },
                Vector3::zeros(),
                radius + half_length,
            ),
            Primitive::Sphere { radius } => (
                Kind::Swept {
                    a: Vector3::zeros(),
                    b: Vector3::zeros(),
                    radius,
                },
                Vector3::zeros(),
                radius,
            ),
            Primitive::Cylinder {
                radius,
                half_length,
            } => (
                Kind::Cylinder {
                    radius,
                    half_length,
                },
                Vector3::zeros(),
                radius.hypot(half_length),
            ),
            Primitive::Box { half_extents: h } => {
                let half = Vector3::from(h);
                (Kind::Cuboid { half }, Vector3::zeros(), half.norm())
            }
            _ => (
                Kind::General,
                Vector3::new(c.x as f64, c.y as f64, c.z as f64),
                bs.radius() as f64,
            ),
        };
        Object {
            link,
            origin: s.origin,
            kind,
            shape: s.shape.clone(),
            centre,
            radius,
        }
    }
}

/// An object posed in the world: its pose and its world bounding sphere.
#[derive(Clone, Copy, Debug)]
pub struct Posed {
    pub pose: Isometry3<f64>,
    pub centre: Vector3<f64>,
}

impl Posed {
    pub fn new(obj: &Object, link_pose: &Isometry3<f64>) -> Self {
        let pose = link_pose * obj.origin;
        let centre = pose.transform_point(&Point3::from(obj.centre)).coords;
        Posed { pose, centre }
    }
}

/// Signed distance between two posed objects with witness points (world)
/// and the unit normal from `a` towards `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Separation {
    pub distance: f64,
    pub point_a: Vector3<f64>,
    pub point_b: Vector3<f64>,
    pub normal: Vector3<f64>,
}

/// Cheap lower bound on the distance (bounding spheres, or a sphere
/// against a box) used to skip exact queries.
pub fn lower_bound(oa: &Object, pa: &Posed, ob: &Object, pb: &Posed) -> f64 {
    match (&oa.kind, &ob.kind) {
        (Kind::Cuboid { half }, _) => point_box(half, &pa.pose, &pb.centre) - ob.radius,
        (_, Kind::Cuboid { half }) => point_box(half, &pb.pose, &pa.centre) - oa.radius,
        _ => (pa.centre - pb.centre).norm() - oa.radius - ob.radius,
    }
}

fn point_box(half: &Vector3<f64>, pose: &Isometry3<f64>, p: &Vector3<f64>) -> f64 {
    let l = pose.inverse_transform_point(&Point3::from(*p)).coords;
    let d = l.abs() - half;
    d.sup(&Vector3::zeros()).norm() + d.max().min(0.0)
}

fn any_perpendicular(v: &Vector3<f64>) -> Vector3<f64> {
    let t = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    v.cross(&t).normalize()
}

/// Exact signed distance (negative: penetration depth).
pub fn separation(oa: &Object, pa: &Posed, ob: &Object, pb: &Posed) -> Separation {
    if let (
        Kind::Swept {
            a: a0,
            b: a1,
            radius: ra,
        },
        Kind::Swept {
            a: b0,
            b: b1,
            radius: rb,
        },
    ) = (&oa.kind, &ob.kind)
    {
        let w = |p: &Posed, v: &Vector3<f64>| p.pose.transform_point(&Point3::from(*v)).coords;
        let (pa0, pa1, pb0, pb1) = (w(pa, a0), w(pa, a1), w(pb, b0), w(pb, b1));
        let (ca, cb) = super::segment::closest_points(&pa0, &pa1, &pb0, &pb1);
        let d = cb - ca;
        let n = d.norm();
        let normal = if n > 1e-12 {
            d / n
        } else {
            // Axes cross: any direction normal to both separates them.
            let c = (pa1 - pa0).cross(&(pb1 - pb0));
            if c.norm() > 1e-12 {
                c.normalize()
            } else {
                any_perpendicular(&(pa1 - pa0 + Vector3::new(0.0, 0.0, 1e-9)))
            }
        };
        return Separation {
            distance: n - ra - rb,
            point_a: ca + normal * *ra,
            point_b: cb - normal * *rb,
            normal,
        };
    }
    if let Kind::Swept { a, b, radius } = &oa.kind {
        if let Some(s) = swept_convex(a, b, *radius, pa, &ob.kind, pb) {
            return s;
        }
    }
    if let Kind::Swept { a, b, radius } = &ob.kind {
        if let Some(s) = swept_convex(a, b, *radius, pb, &oa.kind, pa) {
            return Separation {
                distance: s.distance,
                point_a: s.point_b,
                point_b: s.point_a,
                normal: -s.normal,
            };
        }
    }
    parry_separation(oa, pa, ob, pb)
}

/// Signed distance and outward gradient of a box or cylinder, shape frame.
fn sdf(kind: &Kind, p: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
    let sign = |v: f64| if v < 0.0 { -1.0 } else { 1.0 };
    match kind {
        Kind::Cuboid { half } => {
            let q = p.abs() - half;
            if q.max() > 0.0 {
                let m = q.sup(&Vector3::zeros());
                let n = m.norm();
                let g = Vector3::new(sign(p.x) * m.x, sign(p.y) * m.y, sign(p.z) * m.z) / n;
                Some((n, g))
            } else {
                let k = q.imax();
                let mut g = Vector3::zeros();
                g[k] = sign(p[k]);
                Some((q[k], g))
            }
        }
        Kind::Cylinder {
            radius,
            half_length,
        } => {
            let rho = p.x.hypot(p.z);
            let u = if rho > 1e-12 {
                Vector3::new(p.x / rho, 0.0, p.z / rho)
            } else {
                Vector3::x()
            };
            let y = Vector3::new(0.0, sign(p.y), 0.0);
            let (dr, dy) = (rho - radius, p.y.abs() - half_length);
            Some(if dr > 0.0 && dy > 0.0 {
                let n = dr.hypot(dy);
                (n, (u * dr + y * dy) / n)
            } else if dr > dy {
                (dr, u)
            } else {
                (dy, y)
            })
        }
        _ => None,
    }
}

/// A capsule (segment `a b`, `radius`) against a box or cylinder: the
/// convex signed distance along the segment is minimised by golden section.
fn swept_convex(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    radius: f64,
    ps: &Posed,
    kind: &Kind,
    pc: &Posed,
) -> Option<Separation> {
    sdf(kind, &Vector3::zeros())?;
    // Segment in the convex shape's frame.
    let rel = pc.pose.inverse() * ps.pose;
    let (a, b) = (
        rel.transform_point(&Point3::from(*a)).coords,
        rel.transform_point(&Point3::from(*b)).coords,
    );
    let f = |t: f64| sdf(kind, &(a + (b - a) * t)).map_or(f64::INFINITY, |v| v.0);
    const INV_PHI: f64 = 0.618_033_988_749_895;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    // 0.618^32 ~ 2e-7 of the segment: ~0.01 micrometre here.
    for _ in 0..32 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = f(x2);
        }
    }
    // The ends may beat the interior (a minimum at t = 0 or 1).
    let t = [0.0, 0.5 * (lo + hi), 1.0]
        .into_iter()
        .min_by(|x, y| f(*x).total_cmp(&f(*y)))
        .unwrap_or(0.0);
    let c = a + (b - a) * t;
    let (d, g) = sdf(kind, &c)?;
    let on_convex = c - g * d;
    let on_swept = c - g * radius;
    let w = |v: Vector3<f64>| pc.pose.transform_point(&Point3::from(v)).coords;
    Some(Separation {
        distance: d - radius,
        point_a: w(on_swept),
        point_b: w(on_convex),
        normal: -(pc.pose.rotation * g),
    })
}

fn to_na(v: Vec3) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

fn parry_separation(oa: &Object, pa: &Posed, ob: &Object, pb: &Posed) -> Separation {
    let (ga, gb) = (to_parry_pose(&pa.pose), to_parry_pose(&pb.pose));
    // A prediction this large always yields a contact for convex shapes.
    let far = (oa.radius + ob.radius + (pa.centre - pb.centre).norm()) as f32 + 1.0;
    if let Ok(Some(c)) = query::contact(&ga, &*oa.shape, &gb, &*ob.shape, far) {
        let normal = to_na(c.normal1);
        return Separation {
            distance: c.dist as f64,
            point_a: to_na(c.point1),
            point_b: to_na(c.point2),
            normal,
        };
    }
    // Non-convex pairs: unsigned distance from closest points (0 when touching).
    match query::closest_points(&ga, &*oa.shape, &gb, &*ob.shape, f32::MAX) {
        Ok(query::ClosestPoints::WithinMargin(p1, p2)) => {
            let (a, b) = (to_na(p1), to_na(p2));
            let d = (b - a).norm();
            let normal = if d > 1e-12 {
                (b - a) / d
            } else {
                (pb.centre - pa.centre).normalize()
            };
            Separation {
                distance: d,
                point_a: a,
                point_b: b,
                normal,
            }
        }
        _ => Separation {
            distance: 0.0,
            point_a: pa.centre,
            point_b: pb.centre,
            normal: (pb.centre - pa.centre)
                .try_normalize(1e-12)
                .unwrap_or(Vector3::z()),
        },
    }
}
