//! A mesh drawn triangle by triangle (z-buffer rasterization) rather than
//! ray by ray: each triangle's depth at the pixel centres it covers, the
//! same depth a pixel ray would find (ray-plane crossing), with no
//! per-pixel tree descent. The renderer picks it per mesh where it costs
//! less than rays (raster.rs): a solid's front faces only (closed.rs) are
//! about a quarter of a ray's cost each, in crops as in full frames; a
//! mesh drawn both sides costs about a ray per triangle (docs/performance.md).
//!
//! Used when the whole mesh is beyond the near plane; a mesh that reaches
//! it (the camera inside or beside it) is ray cast instead, since its
//! triangles would need clipping. Without `cull` both sides of a triangle
//! are drawn, as the ray caster sees them.
//!
//! Watertight: each edge's function is evaluated from its two end points in
//! a fixed (lexicographic) order, so the two triangles sharing an edge get
//! the very same f32 at a pixel centre, with opposite signs, and a centre
//! on the edge (value 0) is drawn by both: no pixel falls between them.
use nalgebra::Isometry3;
use parry3d::glamx::Mat4;
use parry3d::math::{Vec3, Vec4};

use super::bvh::RayMesh;
use super::camera::{Camera, Intrinsics};
use super::closed::Holes;
use super::raster::{box_corners, Rect};
use super::runs::{Runs, View as RunView};

/// Relative rounding slack on a triangle's depth range.
const SLACK: f32 = 1e-5;

/// A mesh's triangles for rasterizing: distinct vertices (SoA, padded to a
/// multiple of four with copies of the last) and faces in the BVH's leaf
/// order, so that neighbouring faces share vertices that are still cached.
#[derive(Clone, Debug, Default)]
pub struct Triangles {
    xyz: [Vec<f32>; 3],
    faces: Vec<[u32; 3]>,
    /// The faces in runs, each skipped whole outside the rect (runs.rs).
    runs: Runs,
    /// Whether front faces alone may be drawn, and where not (closed.rs).
    solid: Option<Holes>,
}

impl Triangles {
    /// `tris` in an order that keeps neighbours together (the BVH's).
    pub fn new(tris: &[[Vec3; 3]]) -> Self {
        let mut out = Triangles::default();
        // STL stores each triangle's corners apart: merge equal ones.
        let mut seen = std::collections::HashMap::new();
        let mut points = Vec::new();
        for t in tris {
            let face = t.map(|p| {
                // -0 and 0 are one corner (+ 0.0 makes -0 into 0).
                let key = p.to_array().map(|x| (x + 0.0).to_bits());
                *seen.entry(key).or_insert_with(|| {
                    for (axis, x) in out.xyz.iter_mut().zip(p.to_array()) {
                        axis.push(x);
                    }
                    points.push(p);
                    out.xyz[0].len() as u32 - 1
                })
            });
            out.faces.push(face);
        }
        out.solid = super::closed::solid(&points, &out.faces);
        for axis in &mut out.xyz {
            let last = axis.last().copied().unwrap_or(0.0);
            axis.resize(axis.len().next_multiple_of(4), last);
        }
        out.runs = Runs::new(&out.xyz, &out.faces);
        out
    }

    /// `Some` if the mesh bounds a solid (front faces alone may be drawn),
    /// with the boxes of its holes, where rays must see both sides.
    pub fn solid(&self) -> Option<&Holes> {
        self.solid.as_ref()
    }
}

/// Per-thread scratch, per vertex: camera-frame position, and on screen the
/// pixel centres bounding it as (ceil u, -floor u, ceil v, -floor v), so
/// that a triangle's box of centres is one lane-wise min, beside its pixel
/// coordinates (u, v, 0, 0) in the same cache line.
#[derive(Default)]
pub struct Scratch {
    cam: Vec<Vec3>,
    screen: Vec<Screen>,
    /// The faces to draw.
    live: Vec<u32>,
    /// Per block of four vertices, the draw that projected it last.
    stamp: Vec<u32>,
    draws: u32,
}

/// A vertex on screen, one cache line for both halves.
#[derive(Clone, Copy)]
#[repr(align(32))]
struct Screen([Vec4; 2]);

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
        // Selects rather than a branch: which end is first is a coin toss.
        let swap = q[0] < p[0] || (q[0] == p[0] && q[1] < p[1]);
        let (o, d, s) = (
            if swap { q } else { p },
            if swap { p } else { q },
            if swap { -side } else { side },
        );
        // Negation is exact, so both triangles of an edge still agree.
        Edge {
            ox: o[0],
            oy: o[1],
            dx: (d[0] - o[0]) * s,
            dy: (d[1] - o[1]) * s,
        }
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
/// `cull`: only faces turned towards the camera (valid where the mesh is
/// [`Triangles::solid`], but for its holes, which the caller ray casts).
#[allow(clippy::too_many_arguments)]
pub fn draw(
    m: &RayMesh,
    ws: &mut Scratch,
    rel: &Isometry3<f64>,
    cam: &Camera,
    r: Rect,
    cull: bool,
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
    let projector = Projector::new(rel, k);
    let runs = RunView::of(rel, *k, r);
    let n = tri.xyz[0].len();
    ws.cam.resize(n, Vec3::ZERO);
    ws.screen.resize(n, Screen([Vec4::ZERO; 2]));
    ws.stamp.resize(n / 4, 0);
    ws.draws = ws.draws.wrapping_add(1);
    if ws.draws == 0 {
        ws.stamp.fill(0);
        ws.draws = 1;
    }
    // The rect as (u0, -u1, v0, -v1): a box of centres meets it where
    // max(box, rect) has x + y <= 0 and z + w <= 0.
    let rect = Vec4::new(r.u0 as f32, -(r.u1 as f32), r.v0 as f32, -(r.v1 as f32));
    // Most faces of a small image hold no pixel centre, and half of the
    // rest face away: list the ones to draw without a branch per face.
    ws.live.resize(tri.faces.len(), 0);
    let mut n = 0;
    for run in tri
        .runs
        .runs
        .iter()
        .filter(|run| runs.shows(run, depth, k.width))
    {
        for &b in &tri.runs.blocks[run.blocks.0 as usize..run.blocks.1 as usize] {
            if ws.stamp[b as usize] != ws.draws {
                ws.stamp[b as usize] = ws.draws;
                projector.block(tri, 4 * b as usize, ws);
            }
        }
        let (first, faces) = (
            run.faces.0,
            &tri.faces[run.faces.0 as usize..run.faces.1 as usize],
        );
        for (f, face) in (first..).zip(faces) {
            let [a, b, c] = face.map(|i| &ws.screen[i as usize].0);
            let area = signed_area([a[1], b[1], c[1]]);
            let b = a[0].min(b[0]).min(c[0]).max(rect);
            let meets = (b.x + b.y <= 0.0) & (b.z + b.w <= 0.0);
            // The screen area has the sign of n . pa (n = ab x ac, the camera
            // at 0, every z > 0): negative where the face turns to the camera.
            let shown = if cull {
                area < 0.0
            } else {
                area != 0.0 && !area.is_nan()
            };
            ws.live[n] = f;
            n += usize::from(meets & shown);
        }
    }
    let ws = &*ws;
    for &f in &ws.live[..n] {
        let face = tri.faces[f as usize];
        let b = bounds(ws, &face, rect);
        let bounds = [b.x as i32, -b.y as i32, b.z as i32, -b.w as i32];
        let l = labels.as_mut().map(|(l, label)| (&mut **l, *label));
        draw_triangle(&view, ws, face, bounds, k.width, depth, l);
    }
}

/// Twice the signed area of a triangle on screen, from its corners' (u, v).
#[inline(always)]
fn signed_area([a, b, c]: [Vec4; 3]) -> f32 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// A face's box of pixel centres, within the rect (see [`draw`]).
#[inline(always)]
fn bounds(ws: &Scratch, face: &[u32; 3], rect: Vec4) -> Vec4 {
    let [a, b, c] = face.map(|i| ws.screen[i as usize].0[0]);
    a.min(b).min(c).max(rect)
}

/// Vertices into the camera frame and onto the image, four at a time.
struct Projector {
    m: [[Vec4; 3]; 3],
    t: [Vec4; 3],
    f: [Vec4; 2],
    c: [Vec4; 2],
    /// Far outside the image a point's centres only need to stay outside.
    clamp: [Vec4; 2],
}

impl Projector {
    fn new(rel: &Isometry3<f64>, k: &Intrinsics) -> Self {
        let rm = rel.rotation.to_rotation_matrix();
        let rm = rm.matrix();
        let t = rel.translation.vector;
        Projector {
            m: [0, 1, 2].map(|i| [0, 1, 2].map(|j| Vec4::splat(rm[(i, j)] as f32))),
            t: [t.x, t.y, t.z].map(|x| Vec4::splat(x as f32)),
            f: [k.fx, k.fy].map(|x| Vec4::splat(x as f32)),
            c: [k.cx, k.cy].map(|x| Vec4::splat(x as f32)),
            clamp: [
                Vec4::splat(-2.0),
                Vec4::splat((k.width.max(k.height) + 2) as f32),
            ],
        }
    }

    /// Vertices `i..i + 4` of `tri` into `ws`.
    #[inline(always)]
    fn block(&self, tri: &Triangles, i: usize, ws: &mut Scratch) {
        let [xs, ys, zs] = &tri.xyz;
        let load = |a: &[f32]| Vec4::from_slice(&a[i..i + 4]);
        let (x, y, z) = (load(xs), load(ys), load(zs));
        let row = |r: usize| self.m[r][0] * x + self.m[r][1] * y + self.m[r][2] * z + self.t[r];
        let (px, py, pz) = (row(0), row(1), row(2));
        let iz = Vec4::ONE / pz;
        let u = self.c[0] + self.f[0] * px * iz;
        let v = self.c[1] + self.f[1] * py * iz;
        let [lo, hi] = self.clamp;
        let (cu, cv) = (u.clamp(lo, hi), v.clamp(lo, hi));
        // ceil(x) = -floor(-x); stored as (ceil u, -floor u, ceil v, -floor v).
        // Lanes are vertices: transposed, columns are.
        let boxes = Mat4::from_cols(-(-cu).floor(), -cu.floor(), -(-cv).floor(), -cv.floor());
        let (boxes, uv) = (
            boxes.transpose(),
            Mat4::from_cols(u, v, Vec4::ZERO, Vec4::ZERO).transpose(),
        );
        let cam = Mat4::from_cols(px, py, pz, Vec4::ZERO).transpose();
        for j in 0..4 {
            ws.cam[i + j] = cam.col(j).truncate();
            ws.screen[i + j].0 = [boxes.col(j), uv.col(j)];
        }
    }
}

/// Draws one triangle (corner indices into `ws`) at the pixel centres
/// `bounds` (u0, u1, v0, v1, inclusive) that its box meets; its screen
/// area is neither 0 nor NaN.
///
/// Centres are tested four of a row at a time, with the same f32
/// operations lane by lane as one at a time (no fused multiply-adds); a
/// box of at most 4 x 4 centres (most of them, in a crop) is tested whole
/// before anything else, since many slivers' boxes hold centres that the
/// triangle does not.
#[inline(always)]
fn draw_triangle(
    view: &View,
    ws: &Scratch,
    [i, j, l]: [u32; 3],
    bounds: [i32; 4],
    width: usize,
    depth: &mut [f32],
    labels: Option<(&mut [i32], i32)>,
) {
    let (i, j, l) = (i as usize, j as usize, l as usize);
    let [u0, u1, v0, v1] = bounds;
    let [a, b, c] = [i, j, l].map(|k| ws.screen[k].0[1]);
    let side = signed_area([a, b, c]).signum();
    let edges = [
        Edge::new([b.x, b.y], [c.x, c.y], side),
        Edge::new([c.x, c.y], [a.x, a.y], side),
        Edge::new([a.x, a.y], [b.x, b.y], side),
    ];
    // A box of at most 4 x 4 centres: all of them first, since many a
    // sliver's box holds centres that the triangle does not.
    let small = (u1 - u0 < 4 && v1 - v0 < 4).then(|| {
        let row = Row::new(&edges, u0);
        let columns = 0b1111 >> (3 - (u1 - u0));
        let hits: [u32; 4] = std::array::from_fn(|k| {
            let v = v0 + k as i32;
            if v <= v1 {
                row.inside(&edges, v as f32) & columns
            } else {
                0
            }
        });
        (row, hits)
    });
    if small
        .as_ref()
        .is_some_and(|(_, hits)| hits.iter().all(|&h| h == 0))
    {
        return;
    }
    let mut pixels = Pixels {
        view,
        plane: Plane::new([i, j, l].map(|k| ws.cam[k]), view),
        width,
        depth,
        labels,
    };
    if let Some((row, hits)) = small {
        for (k, &hit) in hits.iter().enumerate() {
            pixels.draw(hit, u0, v0 + k as i32, &row);
        }
        return;
    }
    for v in v0..=v1 {
        for u in (u0..=u1).step_by(4) {
            let row = Row::new(&edges, u);
            let hit = row.inside(&edges, v as f32) & (0b1111 >> (3 - (u1 - u).min(3)));
            pixels.draw(hit, u, v, &row);
        }
    }
}

/// Four pixel centres of a row, from `u`: their u, and each edge's dy (u - ox).
struct Row {
    u: Vec4,
    du: [Vec4; 3],
}

impl Row {
    #[inline(always)]
    fn new(edges: &[Edge; 3], u: i32) -> Self {
        let u = Vec4::splat(u as f32) + Vec4::new(0.0, 1.0, 2.0, 3.0);
        Row {
            u,
            du: edges.map(|e| Vec4::splat(e.dy) * (u - Vec4::splat(e.ox))),
        }
    }

    /// Which of the four centres in row `v` the triangle holds (bits 0-3):
    /// every edge's `dx (v - oy) - dy (u - ox) >= 0`.
    #[inline(always)]
    fn inside(&self, edges: &[Edge; 3], v: f32) -> u32 {
        let at = |k: usize| Vec4::splat(edges[k].dx * (v - edges[k].oy)) - self.du[k];
        (at(0).cmpge(Vec4::ZERO) & at(1).cmpge(Vec4::ZERO) & at(2).cmpge(Vec4::ZERO)).bitmask()
    }
}

/// A triangle's plane, for the depth at a pixel: where the pixel's ray
/// d = ((u - cx) / fx, (v - cy) / fy, 1) crosses n . p = n . pa (z-depth is
/// the ray parameter), kept within the corners' depths.
struct Plane {
    n: Vec3,
    na: f32,
    zlo: f32,
    zhi: f32,
}

impl Plane {
    #[inline(always)]
    fn new([pa, pb, pc]: [Vec3; 3], view: &View) -> Self {
        let n = (pb - pa).cross(pc - pa);
        // A point of the triangle lies between its corners' depths (give or
        // take rounding); this also drops the wild depths of grazing views.
        Plane {
            n,
            na: n.dot(pa),
            zlo: (pa.z.min(pb.z).min(pc.z) * (1.0 - SLACK)).max(view.near),
            zhi: (pa.z.max(pb.z).max(pc.z) * (1.0 + SLACK)).min(view.far),
        }
    }
}

/// Where a triangle's depths go.
struct Pixels<'a, 'b> {
    view: &'a View,
    plane: Plane,
    width: usize,
    depth: &'b mut [f32],
    labels: Option<(&'b mut [i32], i32)>,
}

impl Pixels<'_, '_> {
    /// Draws the centres `hit` (bits) of the four from (u, v) in `row`.
    #[inline(always)]
    fn draw(&mut self, mut hit: u32, u: i32, v: i32, row: &Row) {
        if hit == 0 {
            return;
        }
        let (view, p) = (self.view, &self.plane);
        let ny = Vec4::splat(p.n.y * ((v as f32 - view.c[1]) * view.inv_f[1]) + p.n.z);
        let du = (row.u - Vec4::splat(view.c[0])) * Vec4::splat(view.inv_f[0]);
        let z = (Vec4::splat(p.na) / (Vec4::splat(p.n.x) * du + ny)).to_array();
        let base = v as usize * self.width + u as usize;
        while hit != 0 {
            let k = hit.trailing_zeros() as usize;
            hit &= hit - 1;
            let (z, idx) = (z[k], base + k);
            let d = &mut self.depth[idx];
            if z >= p.zlo && z <= p.zhi && (*d == 0.0 || z < *d) {
                *d = z;
                if let Some((l, label)) = self.labels.as_mut() {
                    l[idx] = *label;
                }
            }
        }
    }
}
