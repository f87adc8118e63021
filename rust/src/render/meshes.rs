//! A mesh with a [`RayMesh`] drawn ray by ray, but only where it can be:
//! over the union of the projected boxes of its BVH root's children (at
//! most 4), row span by row span, rather than over the whole projected
//! bound. (Two levels down, 16 boxes, measured slower: more projecting.)
use nalgebra::Isometry3;

use super::bvh::{RayMesh, Stack};
use super::camera::Camera;
use super::raster::{box_rect, Pixels, Rect};
use super::runs::View as RunView;

/// Per-thread scratch: the traversal stack and the boxes' rectangles.
#[derive(Default)]
pub struct Scratch {
    stack: Stack,
    rects: Vec<Rect>,
}

/// Most spans per row: one per cover box.
const SPANS: usize = 4;

/// Draws `m` (posed at `view.0`, shape-to-camera) into `depth` (and labels,
/// with its label) within `r`, skipping pixels already nearer than `zmin`.
#[allow(clippy::too_many_arguments)]
pub fn draw(
    m: &RayMesh,
    ws: &mut Scratch,
    px: &Pixels,
    view: (&Isometry3<f64>, &Camera),
    r: Rect,
    zmin: f32,
    depth: &mut [f32],
    mut labels: Option<(&mut [i32], i32)>,
) {
    ws.rects.clear();
    for [lo, hi] in m.cover() {
        if let Some((b, _)) = box_rect(*lo, *hi, view.0, view.1) {
            ws.rects.push(b);
        }
    }
    let mut spans = [(0usize, 0usize); SPANS];
    for v in r.v0..=r.v1 {
        // This row's spans, sorted and merged.
        let mut n = 0;
        for b in ws.rects.iter().filter(|b| b.v0 <= v && v <= b.v1) {
            let s = (b.u0.max(r.u0), b.u1.min(r.u1));
            if s.0 > s.1 || n == SPANS {
                continue;
            }
            let mut j = n;
            while j > 0 && spans[j - 1].0 > s.0 {
                spans[j] = spans[j - 1];
                j -= 1;
            }
            spans[j] = s;
            n += 1;
        }
        let mut next = 0; // first column not yet drawn in this row
        for &(a, b) in &spans[..n] {
            let l = labels.as_mut().map(|(l, label)| (&mut **l, *label));
            cast_span(m, &mut ws.stack, px, v, a.max(next), b, zmin, depth, l);
            next = next.max(b + 1);
        }
    }
}

/// Casts `m` at the pixels of `r` that can see through its holes (the
/// faces turned away from the camera were not drawn: [`super::triangles`]).
#[allow(clippy::too_many_arguments)]
pub fn draw_holes(
    m: &RayMesh,
    ws: &mut Scratch,
    px: &Pixels,
    view: (&Isometry3<f64>, &Camera),
    r: Rect,
    zmin: f32,
    depth: &mut [f32],
    mut labels: Option<(&mut [i32], i32)>,
) {
    let Some(holes) = m.raster.solid() else {
        return;
    };
    let screen = RunView::of(view.0, view.1.intrinsics, r);
    let (u1, v1) = (r.u1 as f32, r.v1 as f32);
    for hole in &holes.holes {
        if !screen.meets_box((hole.lo + hole.hi) * 0.5, (hole.hi - hole.lo) * 0.5) {
            continue;
        }
        for t in &hole.cone {
            // Corners on screen (every one beyond the near plane: drawable).
            let p = t.map(|c| screen.project(c));
            let lo = |a: usize| p[0][a].min(p[1][a]).min(p[2][a]) - SEE_THROUGH;
            let hi = |a: usize| p[0][a].max(p[1][a]).max(p[2][a]) + SEE_THROUGH;
            let (tu0, tu1) = (lo(0).ceil().max(r.u0 as f32), hi(0).floor().min(u1));
            let (tv0, tv1) = (lo(1).ceil().max(r.v0 as f32), hi(1).floor().min(v1));
            if tu0 > tu1 || tv0 > tv1 {
                continue;
            }
            for v in tv0 as usize..=tv1 as usize {
                for u in tu0 as usize..=tu1 as usize {
                    if near_triangle(&p, u as f32, v as f32) {
                        let l = labels.as_mut().map(|(l, label)| (&mut **l, *label));
                        cast_span(m, &mut ws.stack, px, v, u, u, zmin, depth, l);
                    }
                }
            }
        }
    }
}

/// How near (pixels) a centre may be to a hole's triangle on screen and
/// still be cast: far more than the rounding of the corners' projections.
const SEE_THROUGH: f32 = 0.05;

/// Whether the centre (u, v) is inside triangle `p` (either winding) or
/// within [`SEE_THROUGH`] of its edges' lines.
fn near_triangle(p: &[[f32; 2]; 3], u: f32, v: f32) -> bool {
    let side = |a: [f32; 2], b: [f32; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let e = dx * (v - a[1]) - dy * (u - a[0]);
        (e, SEE_THROUGH * (dx * dx + dy * dy).sqrt())
    };
    let e = [side(p[0], p[1]), side(p[1], p[2]), side(p[2], p[0])];
    e.iter().all(|&(e, m)| e >= -m) || e.iter().all(|&(e, m)| e <= m)
}

/// Casts the pixels `a..=b` of row `v`, keeping the nearer of each hit and
/// what is drawn; pixels already nearer than `zmin` are skipped.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn cast_span(
    m: &RayMesh,
    stack: &mut Stack,
    px: &Pixels,
    v: usize,
    a: usize,
    b: usize,
    zmin: f32,
    depth: &mut [f32],
    mut labels: Option<(&mut [i32], i32)>,
) {
    let (near, far) = (px.near, px.far);
    let (base, row) = (v * px.width, px.row(v));
    for u in a..=b {
        let idx = base + u;
        let current = if depth[idx] > 0.0 { depth[idx] } else { far };
        if current <= zmin {
            continue;
        }
        let (org, dir, inv_len) = px.ray(row, u);
        if let Some(t) = m.cast(org, dir, (current - near) / inv_len, stack) {
            let z = near + t * inv_len;
            if z < current || depth[idx] == 0.0 {
                depth[idx] = z;
                if let Some((l, label)) = labels.as_mut() {
                    l[idx] = *label;
                }
            }
        }
    }
}
