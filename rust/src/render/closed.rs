//! Whether a mesh may be drawn front faces only: true of the surface of a
//! solid with outward normals. A ray from outside such a surface crosses it
//! first where it enters, through a face turned towards the ray, so the
//! faces turned away can be skipped (the nearest hit is unchanged).
//!
//! Tested on the mesh's own indices (corners welded where bit-equal): every
//! edge is used as often in one direction as in the other (a closed
//! surface; duplicated or non-manifold faces balance too), and every
//! connected part encloses a positive volume (outward normals). CAD meshes
//! often have small holes (edges used once): a ray through one may see the
//! inside, so each hole's bounding box is kept and the renderer ray casts,
//! both sides, the pixels that can see through it (a ray through a hole
//! crosses a surface spanning its edges, inside that box). Holes large
//! against the mesh disqualify it.
use std::collections::HashMap;

use parry3d::math::Vec3;

/// Holes may span at most this fraction of the mesh's extent, summed.
const MAX_HOLES: f32 = 0.25;

/// A mesh that can be drawn front faces only, but for these holes.
#[derive(Clone, Debug, Default)]
pub struct Holes {
    /// Each hole's bounds (lo, hi) in the mesh frame, padded.
    pub boxes: Vec<[Vec3; 2]>,
}

/// `Some(holes)` if `faces` (indices into `vertices`) bound a solid with
/// outward normals but for small holes; `None` if faces turned away from a
/// ray can be its nearest hit.
pub fn solid(vertices: &[Vec3], faces: &[[u32; 3]]) -> Option<Holes> {
    if faces.is_empty() {
        return None;
    }
    // Balance of each undirected edge: +1 per use low -> high, -1 back.
    let mut balance: HashMap<(u32, u32), i32> = HashMap::with_capacity(faces.len() * 2);
    let mut parts = Parts::new(vertices.len());
    for f in faces {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            if a != b {
                *balance.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
                parts.join(a, b);
            }
        }
    }
    // Six times the signed volume of each part (from a corner of the mesh,
    // to keep the products small).
    let o = vertices[faces[0][0] as usize];
    let mut volume: HashMap<u32, f64> = HashMap::new();
    for f in faces {
        let [a, b, c] = f.map(|i| {
            let p = vertices[i as usize] - o;
            nalgebra::Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))
        });
        *volume.entry(parts.root(f[0])).or_default() += a.dot(&b.cross(&c));
    }
    if volume.values().any(|&v| v.is_nan() || v <= 0.0) {
        return None;
    }
    // Holes: the parts of the unbalanced edges' graph, bounded.
    let mut loops = Parts::new(vertices.len());
    let open: Vec<(u32, u32)> = balance
        .iter()
        .filter(|(_, &n)| n != 0)
        .map(|(&e, _)| e)
        .collect();
    for &(a, b) in &open {
        loops.join(a, b);
    }
    let mut bounds: HashMap<u32, [Vec3; 2]> = HashMap::new();
    for &(a, b) in &open {
        for i in [a, b] {
            let p = vertices[i as usize];
            let e = bounds.entry(loops.root(i)).or_insert([p, p]);
            *e = [e[0].min(p), e[1].max(p)];
        }
    }
    let (lo, hi) = vertices.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let extent = (hi - lo).max_element();
    let spans: f32 = bounds.values().map(|[l, h]| (*h - *l).max_element()).sum();
    if spans.is_nan() || spans > MAX_HOLES * extent {
        return None;
    }
    // Padded like the BVH's boxes: their projection must not miss a pixel.
    let pad = Vec3::splat(lo.abs().max(hi.abs()).max_element() * 1e-5 + 1e-9);
    let mut boxes: Vec<[Vec3; 2]> = bounds
        .into_values()
        .map(|[l, h]| [l - pad, h + pad])
        .collect();
    boxes.sort_by(|a, b| a[0].x.total_cmp(&b[0].x));
    Some(Holes { boxes })
}

/// Union-find over vertex indices.
struct Parts(Vec<u32>);

impl Parts {
    fn new(n: usize) -> Self {
        Parts((0..n as u32).collect())
    }

    fn root(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            let up = self.0[self.0[i as usize] as usize];
            self.0[i as usize] = up;
            i = up;
        }
        i
    }

    fn join(&mut self, a: u32, b: u32) {
        let (a, b) = (self.root(a), self.root(b));
        self.0[a.max(b) as usize] = a.min(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cube of side `n` with `n x n` unit squares per side, two outward
    /// triangles each, corners shared.
    fn cube(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let (mut v, mut f) = (Vec::new(), Vec::new());
        let mut index = HashMap::new();
        let mut id = |p: [u32; 3], v: &mut Vec<Vec3>| {
            *index.entry(p).or_insert_with(|| {
                v.push(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
                v.len() as u32 - 1
            })
        };
        for k in 0..3 {
            for side in [0, n] {
                for i in 0..n {
                    for j in 0..n {
                        // (i, j) along axes k + 1, k + 2: counter-clockwise about +k.
                        let at = |a: u32, b: u32| {
                            let mut p = [0; 3];
                            (p[k], p[(k + 1) % 3], p[(k + 2) % 3]) = (side, a, b);
                            p
                        };
                        let mut q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]
                            .map(|p| id(p, &mut v));
                        if side == 0 {
                            q.reverse();
                        }
                        f.push([q[0], q[1], q[2]]);
                        f.push([q[0], q[2], q[3]]);
                    }
                }
            }
        }
        (v, f)
    }

    #[test]
    fn a_closed_outward_cube_is_solid_without_holes() {
        let (v, f) = cube(1);
        assert_eq!((v.len(), f.len()), (8, 12));
        assert!(solid(&v, &f).unwrap().boxes.is_empty());
        let (v, f) = cube(4);
        assert!(solid(&v, &f).unwrap().boxes.is_empty());
    }

    #[test]
    fn inward_normals_and_open_surfaces_are_not_solid() {
        let (v, f) = cube(1);
        let inward: Vec<[u32; 3]> = f.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert!(solid(&v, &inward).is_none());
        // A lid off: a hole as wide as the mesh.
        assert!(solid(&v, &f[2..]).is_none());
        // One face flipped: edges unbalanced all round it, a large hole.
        let mut flipped = f.clone();
        flipped[0] = [f[0][0], f[0][2], f[0][1]];
        assert!(solid(&v, &flipped).is_none());
        assert!(solid(&v, &[]).is_none());
    }

    #[test]
    fn a_small_hole_is_kept_with_its_box() {
        // One unit triangle missing from a cube of side 8: a hole 1/8 as wide.
        let (v, mut f) = cube(8);
        let gone = f.remove(77);
        let holes = solid(&v, &f).unwrap();
        assert_eq!(holes.boxes.len(), 1);
        let [lo, hi] = holes.boxes[0];
        for p in gone.map(|i| v[i as usize]) {
            assert!(
                p.cmpgt(lo).all() && p.cmplt(hi).all(),
                "{p:?} outside {lo:?} {hi:?}"
            );
        }
        assert!((hi - lo).max_element() < 1.01);
        // Three missing in a row: too wide a hole, not solid.
        let (v, mut f) = cube(8);
        f.drain(64..80);
        assert!(solid(&v, &f).is_none());
    }

    #[test]
    fn duplicated_faces_and_separate_parts_balance() {
        let (v, f) = cube(1);
        let mut twice = f.clone();
        twice.extend_from_slice(&f);
        assert!(solid(&v, &twice).unwrap().boxes.is_empty());
        // Two cubes, one far off, as one mesh.
        let mut v2 = v.clone();
        v2.extend(v.iter().map(|p| *p + Vec3::splat(5.0)));
        let mut f2 = f.clone();
        f2.extend(f.iter().map(|t| t.map(|i| i + 8)));
        assert!(solid(&v2, &f2).unwrap().boxes.is_empty());
        // A degenerate face (two corners the same) changes nothing.
        f2.push([0, 0, 1]);
        assert!(solid(&v2, &f2).is_some());
    }
}
