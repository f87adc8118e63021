//! Runs of a mesh's faces, in the BVH's leaf order (so each run is a small
//! patch of surface), with their bounds and the blocks of four vertices
//! they use: the rasterizer skips a run whose box falls outside the image
//! rect, and projects only the vertices of the runs it draws. That matters
//! for a large mesh of which a crop sees a part (the forearm).
use nalgebra::Isometry3;
use parry3d::math::{Vec3, Vec4};

use super::camera::Intrinsics;
use super::raster::Rect;

/// Faces per run.
const RUN: usize = 64;

/// Faces `faces.0..faces.1`, their corners in the vertex blocks (of four)
/// listed at `blocks.0..blocks.1` of [`Runs::blocks`], within a box.
#[derive(Clone, Debug)]
pub struct Run {
    pub faces: (u32, u32),
    pub blocks: (u32, u32),
    centre: Vec3,
    half: Vec3,
}

/// A mesh's runs and the vertex blocks each uses (a run's own corners
/// are mostly new, but it shares some with runs far back in the order).
#[derive(Clone, Debug, Default)]
pub struct Runs {
    pub runs: Vec<Run>,
    pub blocks: Vec<u32>,
}

impl Runs {
    /// The runs of `faces` (corners in `xyz`).
    pub fn new(xyz: &[Vec<f32>; 3], faces: &[[u32; 3]]) -> Self {
        let p = |i: u32| Vec3::new(xyz[0][i as usize], xyz[1][i as usize], xyz[2][i as usize]);
        let mut out = Runs::default();
        for start in (0..faces.len()).step_by(RUN) {
            let end = (start + RUN).min(faces.len());
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            let first = out.blocks.len();
            for f in &faces[start..end] {
                for &i in f {
                    lo = lo.min(p(i));
                    hi = hi.max(p(i));
                    out.blocks.push(i / 4);
                }
            }
            let mut own = out.blocks.split_off(first);
            own.sort_unstable();
            own.dedup();
            out.blocks.extend(own);
            out.runs.push(Run {
                faces: (start as u32, end as u32),
                blocks: (first as u32, out.blocks.len() as u32),
                centre: (lo + hi) * 0.5,
                half: (hi - lo) * 0.5,
            });
        }
        out
    }
}

/// A mesh-to-camera pose (f32 rows: rotation and translation) and the rect
/// drawn, for [`View::meets`].
pub struct View {
    rows: [Vec4; 3],
    k: Intrinsics,
    rect: Rect,
}

impl View {
    pub fn new(rows: [Vec4; 3], k: Intrinsics, rect: Rect) -> Self {
        View { rows, k, rect }
    }

    /// From the mesh-to-camera pose.
    pub fn of(rel: &Isometry3<f64>, k: Intrinsics, rect: Rect) -> Self {
        let rm = rel.rotation.to_rotation_matrix();
        let (m, t) = (rm.matrix(), rel.translation.vector);
        let row = |r: usize| {
            Vec4::new(
                m[(r, 0)] as f32,
                m[(r, 1)] as f32,
                m[(r, 2)] as f32,
                t[r] as f32,
            )
        };
        View::new([row(0), row(1), row(2)], k, rect)
    }

    /// A point's pixel coordinates (u, v); it must be beyond the camera plane.
    pub fn project(&self, p: Vec3) -> [f32; 2] {
        let h = Vec4::new(p.x, p.y, p.z, 1.0);
        let (x, y, z) = (
            self.rows[0].dot(h),
            self.rows[1].dot(h),
            self.rows[2].dot(h),
        );
        let k = &self.k;
        [
            k.cx as f32 + k.fx as f32 * x / z,
            k.cy as f32 + k.fy as f32 * y / z,
        ]
    }

    /// Whether the box `centre +- half` may project onto a pixel centre of
    /// the rect (conservative: the box's camera-frame bounds, a pixel of slack).
    pub fn meets_box(&self, centre: Vec3, half: Vec3) -> bool {
        self.screen(centre, half).is_some()
    }

    /// Whether some face of `run` may be drawn into `depth` (row-major,
    /// `width` wide): its box meets the rect and some pixel there is empty
    /// or farther than the box's nearest point (the meshes nearer the
    /// camera are drawn first).
    pub fn shows(&self, run: &Run, depth: &[f32], width: usize) -> bool {
        let Some((z, [u0, u1, v0, v1])) = self.screen(run.centre, run.half) else {
            return false;
        };
        let r = &self.rect;
        let (u0, u1) = (
            (u0.max(r.u0 as f32)) as usize,
            (u1.min(r.u1 as f32)) as usize,
        );
        let (v0, v1) = (
            (v0.max(r.v0 as f32)) as usize,
            (v1.min(r.v1 as f32)) as usize,
        );
        (v0..=v1).any(|v| {
            depth[v * width + u0..=v * width + u1]
                .iter()
                .any(|&d| d == 0.0 || d > z)
        })
    }

    /// The box's nearest camera z (0 if it reaches the camera plane) and
    /// its pixel bounds (u0, u1, v0, v1) with a pixel of slack, if those
    /// meet the rect.
    fn screen(&self, centre: Vec3, half: Vec3) -> Option<(f32, [f32; 4])> {
        let c = Vec4::new(centre.x, centre.y, centre.z, 1.0);
        let centre = Vec3::new(
            self.rows[0].dot(c),
            self.rows[1].dot(c),
            self.rows[2].dot(c),
        );
        let reach = |r: Vec4| r.x.abs() * half.x + r.y.abs() * half.y + r.z.abs() * half.z;
        let e = Vec3::new(
            reach(self.rows[0]),
            reach(self.rows[1]),
            reach(self.rows[2]),
        ) * (1.0 + 1e-5)
            + Vec3::splat(1e-7);
        let (lo, hi) = (centre - e, centre + e);
        let r = &self.rect;
        if lo.z <= 0.0 {
            let all = [r.u0, r.u1, r.v0, r.v1].map(|x| x as f32);
            return Some((0.0, all));
        }
        let (iz0, iz1) = (1.0 / lo.z, 1.0 / hi.z);
        // x / z over the box: extremes at its corners.
        let span = |a: f32, b: f32| {
            let (p, q, r, s) = (a * iz0, a * iz1, b * iz0, b * iz1);
            (p.min(q).min(r).min(s), p.max(q).max(r).max(s))
        };
        let (x0, x1) = span(lo.x, hi.x);
        let (y0, y1) = span(lo.y, hi.y);
        let k = &self.k;
        let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
        let b = [
            (cx + fx * x0 - 1.0).floor(),
            (cx + fx * x1 + 1.0).ceil(),
            (cy + fy * y0 - 1.0).floor(),
            (cy + fy * y1 + 1.0).ceil(),
        ];
        let outside =
            b[1] < r.u0 as f32 || b[0] > r.u1 as f32 || b[3] < r.v0 as f32 || b[2] > r.v1 as f32;
        // The box's nearest point, less a rounding margin.
        (!outside).then_some((lo.z * (1.0 - 1e-5), b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_outside_the_rect_are_skipped_and_blocks_cover_the_corners() {
        // Two squares side by side at z = 0.5, a run each (64 faces apart).
        let (mut xyz, mut faces) = ([vec![], vec![], vec![]], vec![]);
        for x0 in [-0.2f32, 0.2] {
            let base = xyz[0].len() as u32;
            for (x, y) in [(-0.01, -0.01), (0.01, -0.01), (0.01, 0.01), (-0.01, 0.01)] {
                xyz[0].push(x0 + x);
                xyz[1].push(y);
                xyz[2].push(0.5);
            }
            for _ in 0..32 {
                faces.push([base, base + 1, base + 2]);
                faces.push([base, base + 2, base + 3]);
            }
        }
        let Runs { runs, blocks } = Runs::new(&xyz, &faces);
        assert_eq!(runs.len(), 2);
        assert_eq!(
            (runs[0].blocks, runs[1].blocks, blocks),
            ((0, 1), (1, 2), vec![0, 1])
        );
        let k = Intrinsics::new(100.0, 100.0, 49.5, 49.5, 100, 100).unwrap();
        let id = [Vec4::X, Vec4::Y, Vec4::Z];
        // The left square is at u = 49.5 + 100 (-0.2 +- 0.01) / 0.5 = 7.5..11.5.
        let left = Rect {
            u0: 0,
            u1: 20,
            v0: 0,
            v1: 99,
        };
        let empty = vec![0.0f32; 100 * 100];
        let shows =
            |rect: Rect, run: &Run, depth: &[f32]| View::new(id, k, rect).shows(run, depth, 100);
        assert!(shows(left, &runs[0], &empty) && !shows(left, &runs[1], &empty));
        assert!(
            shows(Rect { u0: 12, ..left }, &runs[0], &empty),
            "a pixel of slack"
        );
        assert!(!shows(Rect { u0: 14, ..left }, &runs[0], &empty));
        // Hidden behind what is drawn: everything nearer than z = 0.5 there.
        let mut near = vec![0.4f32; 100 * 100];
        assert!(!shows(left, &runs[0], &near));
        near[50 * 100 + 9] = 0.0; // one pixel in its box still empty
        assert!(shows(left, &runs[0], &near));
        near[50 * 100 + 9] = 0.6; // or farther
        assert!(shows(left, &runs[0], &near));
    }
}
