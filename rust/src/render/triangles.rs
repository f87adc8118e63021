//! A mesh drawn triangle by triangle (z-buffer rasterization) rather than
//! ray by ray: each triangle's depth at the pixel centres it covers, the
//! same depth a pixel ray would find (ray-plane crossing), with no
//! per-pixel tree descent. The renderer uses it for meshes large on screen
//! (full frames: many pixels per triangle); in small crops a triangle costs
//! about what a pixel's ray through the BVH does, and there are more
//! triangles than rays, so rays stay (docs/performance.md).
//!
//! Used when the whole mesh is beyond the near plane; a mesh that reaches
//! it (the camera inside or beside it) is ray cast instead, since its
//! triangles would need clipping. Both sides of a triangle are drawn, as
//! the ray caster sees them.
//!
//! Watertight: each edge's function is evaluated from its two end points in
//! a fixed (lexicographic) order, so the two triangles sharing an edge get
//! the very same f32 at a pixel centre, with opposite signs, and a centre
//! on the edge (value 0) is drawn by both: no pixel falls between them.
use nalgebra::Isometry3;
use parry3d::math::{Vec3, Vec4};

use super::bvh::RayMesh;
use super::camera::{Camera, Intrinsics};
use super::raster::{box_corners, Rect};

/// Relative rounding slack on a triangle's depth range.
const SLACK: f32 = 1e-5;

/// A mesh's triangles for rasterizing: distinct vertices (SoA, padded to a
/// multiple of four with copies of the last) and faces in the BVH's leaf
/// order, so that neighbouring faces share vertices that are still cached.
#[derive(Clone, Debug, Default)]
pub struct Triangles {
    xyz: [Vec<f32>; 3],
    faces: Vec<[u32; 3]>,
}

impl Triangles {
    /// `tris` in an order that keeps neighbours together (the BVH's).
    pub fn new(tris: &[[Vec3; 3]]) -> Self {
        let mut out = Triangles::default();
        // STL stores each triangle's corners apart: merge equal ones.
        let mut seen = std::collections::HashMap::new();
        for t in tris {
            let face = t.map(|p| {
                let key = p.to_array().map(f32::to_bits);
                *seen.entry(key).or_insert_with(|| {
                    for (axis, x) in out.xyz.iter_mut().zip(p.to_array()) {
                        axis.push(x);
                    }
                    out.xyz[0].len() as u32 - 1
                })
            });
            out.faces.push(face);
        }
        for axis in &mut out.xyz {
            let last = axis.last().copied().unwrap_or(0.0);
            axis.resize(axis.len().next_multiple_of(4), last);
        }
        out
    }
}

/// Per-thread scratch, per vertex: camera-frame position, pixel coordinates,
/// and the pixel centres bounding it as (ceil u, -floor u, ceil v, -floor v),
/// so that a triangle's box of centres is one lane-wise min.
#[derive(Default)]
pub struct Scratch {
    cam: Vec<Vec3>,
    px: Vec<[f32; 2]>,
    centres: Vec<Vec4>,
}

/// Whether [`draw`] can draw `m` posed at `rel` (mesh-to-camera): every
/// cover box corner beyond the near plane.
pub fn drawable(m: &RayMesh, rel: &Isometry3<f64>, cam: &Camera) -> bool {
    // A margin of a micrometre covers the f32 rounding of the posed vertices.
    let near = cam.near + 1e-6;
    m.cover()
        .iter()
        .all(|&[lo, hi]| box_corners(lo, hi, rel).all(|c| c.z > near))
}

/// An edge function `e(u, v) = dx (v - oy) - dy (u - ox)`, signed so that
/// it is >= 0 on the triangle's side.
#[derive(Clone, Copy)]
struct Edge {
    ox: f32,
    oy: f32,
    dx: f32,
    dy: f32,
}

impl Edge {
    /// The edge `p -> q` of a triangle wound with signed screen area of
    /// sign `side`, computed from the lexicographically smaller end point.
    #[inline(always)]
    fn new(p: [f32; 2], q: [f32; 2], side: f32) -> Self {
        let (o, d, s) = if (p[0], p[1]) <= (q[0], q[1]) {
            (p, q, side)
        } else {
            (q, p, -side)
        };
        // Negation is exact, so both triangles of an edge still agree.
        Edge {
            ox: o[0],
            oy: o[1],
            dx: (d[0] - o[0]) * s,
            dy: (d[1] - o[1]) * s,
        }
    }

    #[inline(always)]
    fn at(&self, u: f32, v: f32) -> f32 {
        self.dx * (v - self.oy) - self.dy * (u - self.ox)
    }
}

/// A camera's constants, in f32.
struct View {
    c: [f32; 2],
    inv_f: [f32; 2],
    near: f32,
    far: f32,
}

/// Draws `m` (posed at `rel`, mesh-to-camera; [`drawable`] must hold) into
/// `depth` (and labels, with its label) within `r`, nearest surface kept.
pub fn draw(
    m: &RayMesh,
    ws: &mut Scratch,
    rel: &Isometry3<f64>,
    cam: &Camera,
    r: Rect,
    depth: &mut [f32],
    mut labels: Option<(&mut [i32], i32)>,
) {
    let k = &cam.intrinsics;
    let view = View {
        c: [k.cx as f32, k.cy as f32],
        inv_f: [(1.0 / k.fx) as f32, (1.0 / k.fy) as f32],
        near: cam.near as f32,
        far: cam.far as f32,
    };
    let tri = &m.raster;
    project(tri, rel, k, ws);
    // The rect as (u0, -u1, v0, -v1): a box of centres meets it where
    // max(box, rect) has x + y <= 0 and z + w <= 0.
    let rect = Vec4::new(r.u0 as f32, -(r.u1 as f32), r.v0 as f32, -(r.v1 as f32));
    for &face in &tri.faces {
        let [a, b, c] = face.map(|i| ws.centres[i as usize]);
        let b = a.min(b).min(c).max(rect);
        if b.x + b.y > 0.0 || b.z + b.w > 0.0 {
            continue;
        }
        let bounds = [b.x as i32, -b.y as i32, b.z as i32, -b.w as i32];
        let l = labels.as_mut().map(|(l, label)| (&mut **l, *label));
        draw_triangle(&view, ws, face, bounds, k.width, depth, l);
    }
}

/// Every vertex of `tri` into the camera frame and onto the image, four at
/// a time.
fn project(tri: &Triangles, rel: &Isometry3<f64>, k: &Intrinsics, ws: &mut Scratch) {
    let rm = rel.rotation.to_rotation_matrix();
    let rm = rm.matrix();
    let t = rel.translation.vector;
    let m = |i: usize, j: usize| Vec4::splat(rm[(i, j)] as f32);
    let (fx, fy) = (Vec4::splat(k.fx as f32), Vec4::splat(k.fy as f32));
    let (cx, cy) = (Vec4::splat(k.cx as f32), Vec4::splat(k.cy as f32));
    // Far outside the image a point's centres only need to stay outside.
    let (lo, hi) = (
        Vec4::splat(-2.0),
        Vec4::splat((k.width.max(k.height) + 2) as f32),
    );
    let n = tri.xyz[0].len();
    ws.cam.resize(n, Vec3::ZERO);
    ws.px.resize(n, [0.0; 2]);
    ws.centres.resize(n, Vec4::ZERO);
    let [xs, ys, zs] = &tri.xyz;
    for i in (0..n).step_by(4) {
        let load = |a: &[f32]| Vec4::from_slice(&a[i..i + 4]);
        let (x, y, z) = (load(xs), load(ys), load(zs));
        let row =
            |r: usize, t: f64| m(r, 0) * x + m(r, 1) * y + m(r, 2) * z + Vec4::splat(t as f32);
        let (px, py, pz) = (row(0, t.x), row(1, t.y), row(2, t.z));
        let iz = Vec4::ONE / pz;
        let u = cx + fx * px * iz;
        let v = cy + fy * py * iz;
        let (cu, cv) = (u.clamp(lo, hi), v.clamp(lo, hi));
        // ceil(x) = -floor(-x); stored as (ceil u, -floor u, ceil v, -floor v).
        let lanes =
            [-(-cu).floor(), -cu.floor(), -(-cv).floor(), -cv.floor()].map(|l| l.to_array());
        let (px, py, pz) = (px.to_array(), py.to_array(), pz.to_array());
        let (u, v) = (u.to_array(), v.to_array());
        for j in 0..4 {
            ws.cam[i + j] = Vec3::new(px[j], py[j], pz[j]);
            ws.px[i + j] = [u[j], v[j]];
            ws.centres[i + j] = Vec4::new(lanes[0][j], lanes[1][j], lanes[2][j], lanes[3][j]);
        }
    }
}

/// Draws one triangle (corner indices into `ws`) at the pixel centres
/// `bounds` (u0, u1, v0, v1, inclusive) that its box meets.
#[inline(always)]
fn draw_triangle(
    view: &View,
    ws: &Scratch,
    [i, j, l]: [u32; 3],
    bounds: [i32; 4],
    width: usize,
    depth: &mut [f32],
    mut labels: Option<(&mut [i32], i32)>,
) {
    let (i, j, l) = (i as usize, j as usize, l as usize);
    let [u0, u1, v0, v1] = bounds;
    let (a, b, c) = (ws.px[i], ws.px[j], ws.px[l]);
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if area.is_nan() || area == 0.0 {
        return; // seen edge-on: no pixel ray crosses it
    }
    let side = area.signum();
    let edges = [
        Edge::new(b, c, side),
        Edge::new(c, a, side),
        Edge::new(a, b, side),
    ];
    // Depth of pixel (u, v): where its ray d = ((u - cx) / fx, (v - cy) / fy, 1)
    // crosses the plane n . p = n . pa; z-depth is the ray parameter.
    let (pa, pb, pc) = (ws.cam[i], ws.cam[j], ws.cam[l]);
    let n = (pb - pa).cross(pc - pa);
    let na = n.dot(pa);
    // A point of the triangle lies between its corners' depths (give or
    // take rounding); this also drops the wild depths of grazing views.
    let zlo = (pa.z.min(pb.z).min(pc.z) * (1.0 - SLACK)).max(view.near);
    let zhi = (pa.z.max(pb.z).max(pc.z) * (1.0 + SLACK)).min(view.far);
    for v in v0..=v1 {
        let vf = v as f32;
        let ny = n.y * ((vf - view.c[1]) * view.inv_f[1]) + n.z;
        let base = v as usize * width;
        for u in u0..=u1 {
            let uf = u as f32;
            let inside = (edges[0].at(uf, vf) >= 0.0)
                & (edges[1].at(uf, vf) >= 0.0)
                & (edges[2].at(uf, vf) >= 0.0);
            if !inside {
                continue;
            }
            let z = na / (n.x * ((uf - view.c[0]) * view.inv_f[0]) + ny);
            let idx = base + u as usize;
            if z >= zlo && z <= zhi && (depth[idx] == 0.0 || z < depth[idx]) {
                depth[idx] = z;
                if let Some((l, label)) = labels.as_mut() {
                    l[idx] = *label;
                }
            }
        }
    }
}
