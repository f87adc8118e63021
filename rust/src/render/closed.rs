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
//! inside, so each hole is kept as a cone of triangles from one of its
//! corners over its edges (a surface spanning it: a ray through the hole
//! crosses one of them), and the renderer ray casts, both sides, the
//! pixels inside those triangles on screen.
use std::collections::HashMap;

use parry3d::math::Vec3;

/// A mesh that can be drawn front faces only, but for these holes.
#[derive(Clone, Debug, Default)]
pub struct Holes {
    pub holes: Vec<Hole>,
}

/// One hole, in the mesh frame: its bounds, padded, and triangles that
/// span it (a ray through the hole crosses one of them).
#[derive(Clone, Debug)]
pub struct Hole {
    pub lo: Vec3,
    pub hi: Vec3,
    pub cone: Vec<[Vec3; 3]>,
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
    // Holes: the parts of the unbalanced edges' graph, each spanned by a
    // cone of triangles from one of its corners over its edges.
    let mut loops = Parts::new(vertices.len());
    let mut open: Vec<(u32, u32)> = balance
        .iter()
        .filter(|(_, &n)| n != 0)
        .map(|(&e, _)| e)
        .collect();
    open.sort_unstable();
    for &(a, b) in &open {
        loops.join(a, b);
    }
    let mut holes: HashMap<u32, Hole> = HashMap::new();
    for &(a, b) in &open {
        let root = loops.root(a);
        let apex = vertices[root as usize];
        let hole = holes.entry(root).or_insert(Hole {
            lo: apex,
            hi: apex,
            cone: Vec::new(),
        });
        let (pa, pb) = (vertices[a as usize], vertices[b as usize]);
        hole.lo = hole.lo.min(pa).min(pb);
        hole.hi = hole.hi.max(pa).max(pb);
        if a != root && b != root {
            hole.cone.push([apex, pa, pb]);
        }
    }
    let mut holes: Vec<Hole> = holes.into_values().collect();
    holes.sort_by(|a, b| a.lo.x.total_cmp(&b.lo.x));
    // Padded like the BVH's boxes: their projection must not miss a pixel.
    let (lo, hi) = vertices.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let pad = Vec3::splat(lo.abs().max(hi.abs()).max_element() * 1e-5 + 1e-9);
    for h in &mut holes {
        (h.lo, h.hi) = (h.lo - pad, h.hi + pad);
    }
    Some(Holes { holes })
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
        assert!(solid(&v, &f).unwrap().holes.is_empty());
        let (v, f) = cube(4);
        assert!(solid(&v, &f).unwrap().holes.is_empty());
    }

    #[test]
    fn inward_normals_are_not_solid_and_open_edges_are_holes() {
        let (v, f) = cube(1);
        let inward: Vec<[u32; 3]> = f.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert!(solid(&v, &inward).is_none());
        assert!(solid(&v, &[]).is_none());
        // The lid off: one hole, its square spanned by two triangles.
        let holes = solid(&v, &f[2..]).unwrap().holes;
        assert_eq!(holes.len(), 1);
        assert_eq!(holes[0].cone.len(), 2);
        let area: f32 = holes[0]
            .cone
            .iter()
            .map(|[a, b, c]| (*b - *a).cross(*c - *a).length() / 2.0)
            .sum();
        assert!((area - 1.0).abs() < 1e-6, "{area}");
        // One face flipped: its edges are all unbalanced, a hole that it fills.
        let mut flipped = f.clone();
        flipped[0] = [f[0][0], f[0][2], f[0][1]];
        let holes = solid(&v, &flipped).unwrap().holes;
        assert_eq!(holes.len(), 1);
        assert_eq!(holes[0].cone.len(), 1);
    }

    #[test]
    fn a_small_hole_is_spanned_by_its_cone() {
        // One unit triangle missing from a cube of side 8.
        let (v, mut f) = cube(8);
        let gone = f.remove(77);
        let holes = solid(&v, &f).unwrap().holes;
        assert_eq!(holes.len(), 1);
        let h = &holes[0];
        let mut corners: Vec<[u32; 3]> = h.cone[0]
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect();
        let mut want: Vec<[u32; 3]> = gone
            .iter()
            .map(|&i| v[i as usize].to_array().map(f32::to_bits))
            .collect();
        corners.sort_unstable();
        want.sort_unstable();
        assert_eq!((h.cone.len(), corners), (1, want));
        for p in gone.map(|i| v[i as usize]) {
            assert!(p.cmpgt(h.lo).all() && p.cmplt(h.hi).all());
        }
    }

    #[test]
    fn duplicated_faces_and_separate_parts_balance() {
        let (v, f) = cube(1);
        let mut twice = f.clone();
        twice.extend_from_slice(&f);
        assert!(solid(&v, &twice).unwrap().holes.is_empty());
        // Two cubes, one far off, as one mesh.
        let mut v2 = v.clone();
        v2.extend(v.iter().map(|p| *p + Vec3::splat(5.0)));
        let mut f2 = f.clone();
        f2.extend(f.iter().map(|t| t.map(|i| i + 8)));
        assert!(solid(&v2, &f2).unwrap().holes.is_empty());
        // A degenerate face (two corners the same) changes nothing.
        f2.push([0, 0, 1]);
        assert!(solid(&v2, &f2).is_some());
    }
}
