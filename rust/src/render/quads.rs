//! A mesh drawn by 2x2 pixel quads: the four rays of a quad traverse the
//! mesh's BVH together ([`RayMesh::cast4`]), so that the nodes they share,
//! most of them, are fetched and tested once. Per pixel, the same f32 as
//! a ray at a time.
use super::bvh::{RayMesh, Stack, F4};
use super::raster::{Pixels, Rect};

/// Draws mesh `m` over rectangle `r` of `depth` (and labels, with its
/// label), skipping pixels already nearer than `zmin`.
pub fn draw_mesh(
    m: &RayMesh,
    stack: &mut Stack,
    px: &Pixels,
    r: Rect,
    zmin: f32,
    depth: &mut [f32],
    mut labels: Option<(&mut [i32], i32)>,
) {
    let (near, far) = (px.near, px.far);
    for v in (r.v0..=r.v1).step_by(2) {
        for u in (r.u0..=r.u1).step_by(2) {
            let mut o = [F4::splat(0.0); 3];
            let mut d = [F4::splat(0.0); 3];
            let mut max = F4::splat(-1.0);
            let mut idx = [usize::MAX; 4];
            let mut scale = [0.0f32; 4];
            let mut current = [0.0f32; 4];
            for lane in 0..4 {
                let (pu, pv) = (u + (lane & 1), v + (lane >> 1));
                if pu > r.u1 || pv > r.v1 {
                    continue;
                }
                let i = pv * px.width + pu;
                let c = if depth[i] > 0.0 { depth[i] } else { far };
                if c <= zmin {
                    continue;
                }
                let (org, dir, inv_len) = px.ray(pu, pv);
                for k in 0..3 {
                    o[k].0[lane] = org[k];
                    d[k].0[lane] = dir[k];
                }
                max.0[lane] = (c - near) / inv_len;
                (idx[lane], scale[lane], current[lane]) = (i, inv_len, c);
            }
            if idx == [usize::MAX; 4] {
                continue;
            }
            let t = m.cast4(o, d, max, stack);
            for lane in 0..4 {
                let i = idx[lane];
                if i == usize::MAX || !(t.0[lane] < max.0[lane]) {
                    continue;
                }
                let z = near + t.0[lane] * scale[lane];
                if z < current[lane] || depth[i] == 0.0 {
                    depth[i] = z;
                    if let Some((l, label)) = labels.as_mut() {
                        l[i] = *label;
                    }
                }
            }
        }
    }
}
