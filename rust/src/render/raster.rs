//! The ray caster: one ray per pixel centre, cast with parry against each
//! shape only inside that shape's projected bounding box, nearest hit kept.
//!
//! Rays start on the near plane and see surfaces from both sides, so a
//! camera inside a shape sees that shape's inner wall; nothing nearer than
//! `near` or farther than `far` is drawn. Depth is z along the optical axis.
use nalgebra::{Isometry3, Point3};
use parry3d::math::Vec3;
use parry3d::query::Ray;
use parry3d::shape::Shape;

use super::rays::Caster;

use super::camera::Camera;
use super::scene::Scene;
use crate::error::{Error, Result};
use crate::model::geometry::to_parry_pose;

/// Triangles a mesh may have per pixel of its screen box and still be
/// rasterized, front faces only, rather than ray cast (measured on the
/// Shadow hand's meshes in 100x100 crops, docs/performance.md).
const FRONT_FACES_PER_RAY: f64 = 4.0;

/// Inclusive pixel rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub u0: usize,
    pub u1: usize,
    pub v0: usize,
    pub v1: usize,
}

/// Pixels whose rays can hit `shape` posed at `rel` (shape-to-camera) and a
/// lower bound of its z-depth, or `None` if no ray can hit it: the
/// projection of the shape's local AABB corners.
pub fn screen_rect(shape: &dyn Shape, rel: &Isometry3<f64>, cam: &Camera) -> Option<(Rect, f64)> {
    let aabb = shape.compute_local_aabb();
    box_rect(aabb.mins, aabb.maxs, rel, cam)
}

/// The eight corners of the box `lo..hi`, posed at `rel`.
pub fn box_corners(
    lo: Vec3,
    hi: Vec3,
    rel: &Isometry3<f64>,
) -> impl Iterator<Item = Point3<f64>> + '_ {
    (0..8).map(move |i| {
        let pick = |bit: usize, a: f32, b: f32| f64::from(if i & bit == 0 { a } else { b });
        rel * Point3::new(
            pick(1, lo.x, hi.x),
            pick(2, lo.y, hi.y),
            pick(4, lo.z, hi.z),
        )
    })
}

/// [`screen_rect`] of the box `lo..hi` in a frame posed at `rel`.
pub fn box_rect(lo: Vec3, hi: Vec3, rel: &Isometry3<f64>, cam: &Camera) -> Option<(Rect, f64)> {
    let k = &cam.intrinsics;
    let ([umin, umax, vmin, vmax], zmin, zmax) = corner_bounds(lo, hi, rel, cam);
    if zmax < cam.near || zmin > cam.far {
        return None;
    }
    let (w, h) = (k.width as f64, k.height as f64);
    if zmin <= cam.near {
        // Corners at or behind the camera plane: their projections bound nothing.
        let all = Rect {
            u0: 0,
            u1: k.width - 1,
            v0: 0,
            v1: k.height - 1,
        };
        return Some((all, cam.near));
    }
    // One pixel of slack absorbs f32 rounding of the pose.
    let (u0, u1) = (
        (umin - 1.0).floor().max(0.0),
        (umax + 1.0).ceil().min(w - 1.0),
    );
    let (v0, v1) = (
        (vmin - 1.0).floor().max(0.0),
        (vmax + 1.0).ceil().min(h - 1.0),
    );
    if u0 > u1 || v0 > v1 {
        return None;
    }
    let r = Rect {
        u0: u0 as usize,
        u1: u1 as usize,
        v0: v0 as usize,
        v1: v1 as usize,
    };
    Some((r, zmin))
}

/// The area (pixels) of the box `lo..hi`'s screen bounds, unclipped; +inf
/// if a corner is not beyond the near plane.
fn screen_area(lo: Vec3, hi: Vec3, rel: &Isometry3<f64>, cam: &Camera) -> f64 {
    let ([u0, u1, v0, v1], zmin, _) = corner_bounds(lo, hi, rel, cam);
    if zmin <= cam.near {
        return f64::INFINITY;
    }
    (u1 - u0 + 1.0) * (v1 - v0 + 1.0)
}

/// The pixel bounds (u0, u1, v0, v1) of the box `lo..hi` posed at `rel`
/// (of its corners in front of the camera), and its corners' z range.
fn corner_bounds(lo: Vec3, hi: Vec3, rel: &Isometry3<f64>, cam: &Camera) -> ([f64; 4], f64, f64) {
    let k = &cam.intrinsics;
    let mut b = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
    let (mut zmin, mut zmax) = (f64::MAX, f64::MIN);
    for c in box_corners(lo, hi, rel) {
        zmin = zmin.min(c.z);
        zmax = zmax.max(c.z);
        if c.z > 0.0 {
            let (u, v) = (k.cx + k.fx * c.x / c.z, k.cy + k.fy * c.y / c.z);
            b = [b[0].min(u), b[1].max(u), b[2].min(v), b[3].max(v)];
        }
    }
    (b, zmin, zmax)
}

/// One shape's pixel rays, in the shape's frame: origin fixed, direction
/// affine in (u, v) with camera z 1, so that time of impact along it is
/// the z-depth.
pub struct Pixels {
    pub origin: Vec3,
    pub du: Vec3,
    pub dv: Vec3,
    pub d0: Vec3,
    pub near: f32,
    pub far: f32,
    pub width: usize,
}

impl Pixels {
    /// Pixel (u, v)'s ray from the near plane: origin, unit direction (parry's
    /// GJK casts of hulls assume unit directions) and 1 / |z-scaled direction|.
    /// `row`: [`Self::row`] of the pixel's row v.
    #[inline(always)]
    pub fn ray(&self, row: Vec3, u: usize) -> (Vec3, Vec3, f32) {
        let dir = row + self.du * u as f32;
        let inv_len = dir.length_recip();
        (self.origin + dir * self.near, dir * inv_len, inv_len)
    }

    #[inline(always)]
    pub fn row(&self, v: usize) -> Vec3 {
        self.d0 + self.dv * v as f32
    }
}

/// Reusable per-thread scratch for [`render_with`]: the shapes in view,
/// nearest first, and the mesh pass's.
#[derive(Default)]
pub struct Workspace {
    visible: Vec<(f32, usize, Rect)>,
    mesh: super::meshes::Scratch,
    triangles: super::triangles::Scratch,
}

/// Renders `scene` from `cam` into `depth` (metres, 0 = no hit) and, if
/// given, `labels` (the hit shape's label, -1 = none); both row-major
/// `height x width`. Allocates a [`Workspace`]; see [`render_with`].
pub fn render(
    scene: &Scene,
    cam: &Camera,
    depth: &mut [f32],
    labels: Option<&mut [i32]>,
) -> Result<()> {
    render_with(&mut Workspace::default(), scene, cam, depth, labels)
}

/// [`render`] with reused scratch: allocates nothing once `ws` has grown.
pub fn render_with(
    ws: &mut Workspace,
    scene: &Scene,
    cam: &Camera,
    depth: &mut [f32],
    mut labels: Option<&mut [i32]>,
) -> Result<()> {
    let k = cam.intrinsics;
    let n = k.pixels();
    let check = |what: &str, len: usize| {
        if len == n {
            Ok(())
        } else {
            Err(Error::Shape {
                what: what.into(),
                expected: format!("{} x {} = {n} pixels", k.height, k.width),
                got: len.to_string(),
            })
        }
    };
    check("depth buffer", depth.len())?;
    if let Some(l) = labels.as_deref() {
        check("label buffer", l.len())?;
    }
    depth.fill(0.0);
    if let Some(l) = labels.as_deref_mut() {
        l.fill(-1);
    }
    let world_to_cam = cam.pose.inverse();
    // Nearest first, so that occluded pixels are skipped by their depth bound.
    ws.visible.clear();
    for (i, s) in scene.shapes.iter().enumerate() {
        if let Some((r, zmin)) = screen_rect(&*s.shape, &(world_to_cam * s.pose), cam) {
            ws.visible.push((zmin as f32, i, r));
        }
    }
    ws.visible.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let (near, far) = (cam.near as f32, cam.far as f32);
    // Longest z-scaled pixel ray: how far from the camera a ray may start.
    let (w, h) = ((k.width - 1) as f64, (k.height - 1) as f64);
    let reach = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
        .map(|(u, v)| ((u - k.cx) / k.fx).hypot((v - k.cy) / k.fy).hypot(1.0))
        .into_iter()
        .fold(1.0, f64::max) as f32;
    for &(zmin, i, r) in &ws.visible {
        let s = &scene.shapes[i];
        let rel = world_to_cam * s.pose;
        let p = to_parry_pose(&rel);
        let inv = p.rotation.inverse();
        let origin = p.inverse_transform_point(Vec3::ZERO);
        let px = Pixels {
            origin,
            du: inv * Vec3::new((1.0 / k.fx) as f32, 0.0, 0.0),
            dv: inv * Vec3::new(0.0, (1.0 / k.fy) as f32, 0.0),
            d0: inv * Vec3::new((-k.cx / k.fx) as f32, (-k.cy / k.fy) as f32, 1.0),
            near,
            far,
            width: k.width,
        };
        if let Some(m) = s.mesh.as_deref() {
            let l = labels.as_deref_mut().map(|l| (l, s.label));
            // Rays or triangles, by which costs less (docs/performance.md):
            // a pixel's ray costs about what a triangle costs drawn both
            // sides, or several triangles drawn front faces only.
            let pixels = ((r.u1 - r.u0 + 1) * (r.v1 - r.v0 + 1)) as f64;
            let solid = m.raster.solid().is_some();
            // Drawn front faces only, the faces in runs outside the image
            // cost next to nothing: count those in its share of the box.
            let (per_pixel, faces) = if solid {
                let aabb = s.shape.compute_local_aabb();
                let seen = (pixels / screen_area(aabb.mins, aabb.maxs, &rel, cam)).min(1.0);
                (FRONT_FACES_PER_RAY, m.triangles() as f64 * seen)
            } else {
                (0.5, m.triangles() as f64)
            };
            if faces <= per_pixel * pixels && super::triangles::drawable(m, &rel, cam) {
                super::triangles::draw(m, &mut ws.triangles, &rel, cam, r, solid, depth, l);
                let l = labels.as_deref_mut().map(|l| (l, s.label));
                super::meshes::draw_holes(m, &mut ws.mesh, &px, (&rel, cam), r, zmin, depth, l);
                continue;
            }
            super::meshes::draw(m, &mut ws.mesh, &px, (&rel, cam), r, zmin, depth, l);
            continue;
        }
        // Exact fast paths need every ray origin (on the near plane) outside.
        let outside = s.shape.distance_to_local_point(origin, true) > near * reach + 1e-4;
        let caster = Caster::new(&*s.shape, outside);
        for v in r.v0..=r.v1 {
            let (base, row) = (v * k.width, px.row(v));
            for u in r.u0..=r.u1 {
                let idx = base + u;
                let current = if depth[idx] > 0.0 { depth[idx] } else { far };
                if current <= zmin {
                    continue;
                }
                let (org, dir, inv_len) = px.ray(row, u);
                if let Some(t) = caster.cast(&Ray::new(org, dir), (current - near) / inv_len) {
                    let z = near + t * inv_len;
                    if z < current || depth[idx] == 0.0 {
                        depth[idx] = z;
                        if let Some(l) = labels.as_deref_mut() {
                            l[idx] = s.label;
                        }
                    }
                }
            }
        }
    }
    Ok(())
}
