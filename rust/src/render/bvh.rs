//! A flat 4-wide BVH over a triangle mesh, for depth rays: built once per
//! mesh when it is loaded, in the mesh's own frame, so that a posed mesh
//! is ray cast by moving the ray, never the triangles.
//!
//! Triangles sit four to a block in SoA layout with the edges and normal
//! precomputed, and are tested with parry's own ray-triangle arithmetic
//! (`local_ray_intersection_with_triangle`), so that a hit is the very f32
//! that parry's `TriMesh` cast returns. Box tests are conservative (padded
//! bounds, a rounding margin on the far distance): they never drop a
//! triangle that the ray hits, so the nearest hit equals a brute-force
//! search over all triangles.
use parry3d::math::{Vec3, Vec4};

/// Four f32 lanes (four triangles, or a node's four children): glam's
/// `Vec4`, SSE2 on x86-64 and NEON on aarch64. Lane-wise IEEE arithmetic
/// without fused multiply-adds, so each lane rounds like scalar code.
pub(super) type F4 = Vec4;

/// Dot product of SoA vectors, in glam's order: (x x' + y y') + z z'.
#[inline(always)]
fn dot(a: &[F4; 3], b: &[F4; 3]) -> F4 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Four triangles: corner `a`, edges `ab`, `ac` and normal `ab x ac`, SoA.
/// Padding lanes are all zero: their normal is zero, so they are never hit.
#[derive(Clone, Debug, Default)]
pub(super) struct Block {
    pub(super) a: [F4; 3],
    pub(super) ab: [F4; 3],
    pub(super) ac: [F4; 3],
    pub(super) n: [F4; 3],
}

/// Up to four children: bounds SoA (lo x y z, hi x y z) and child codes.
#[derive(Clone, Debug)]
pub(super) struct Node {
    pub(super) bounds: [F4; 6],
    pub(super) child: [u32; 4],
}

/// Child codes: a node index, a block index with `LEAF` set, or `EMPTY`.
pub(super) const LEAF: u32 = 1 << 31;
pub(super) const EMPTY: u32 = u32::MAX;
/// Triangles per block, and at most per leaf.
pub(super) const WIDTH: usize = 4;
/// Relative rounding margin on box distances: 2 gamma_3 of Ize's robust
/// traversal (each slab distance is off by at most three roundings).
const MARGIN: f32 = 1.0 + 4.0 * f32::EPSILON;
/// Binary build depth past which splits fall back to the median, which
/// bounds the tree depth and so the traversal stack.
pub(super) const SAH_DEPTH: usize = 40;
const STACK: usize = 256;

/// A triangle mesh's BVH for ray casts; see the module docs.
#[derive(Clone, Debug)]
pub struct RayMesh {
    pub(super) nodes: Vec<Node>,
    pub(super) blocks: Vec<Block>,
    /// Code of the root: a node, or a leaf for a mesh of at most four triangles.
    pub(super) root: u32,
    pub(super) triangles: usize,
    /// The root's children's padded boxes (at most 4), which cover every
    /// triangle: what the renderer projects to find the pixels to cast.
    pub(super) cover: Vec<[Vec3; 2]>,
    /// The same triangles for rasterizing.
    pub(super) raster: super::triangles::Triangles,
}

/// A ray prepared for box tests: origin, unit direction, inverse direction
/// and, per axis, which bound is the near one.
struct BoxRay {
    org: [F4; 3],
    inv: [F4; 3],
    near: [usize; 3],
    far: [usize; 3],
}

impl RayMesh {
    /// Builds the BVH; `indices` must index into `vertices`.
    pub fn new(vertices: &[Vec3], indices: &[[u32; 3]]) -> Self {
        let tris: Vec<[Vec3; 3]> = indices
            .iter()
            .map(|t| t.map(|i| vertices[i as usize]))
            .collect();
        let (mut mesh, order) = super::bvh_build::build(&tris);
        // In the BVH's leaf order, neighbours in space stay together.
        let sorted: Vec<[Vec3; 3]> = order.iter().map(|&i| tris[i]).collect();
        mesh.raster = super::triangles::Triangles::new(&sorted);
        mesh
    }

    pub fn triangles(&self) -> usize {
        self.triangles
    }

    /// Boxes (lo, hi) that together hold every triangle, at most 4.
    pub fn cover(&self) -> &[[Vec3; 2]] {
        &self.cover
    }

    /// Nearest crossing `t < max` of the ray `origin + t dir` (unit `dir`)
    /// with any triangle, either side: parry's `TriMesh::cast_local_ray`
    /// with `solid = false`. `stack`: reusable traversal scratch.
    #[inline]
    pub fn cast(&self, origin: Vec3, dir: Vec3, max: f32, stack: &mut Stack) -> Option<f32> {
        if self.root == EMPTY {
            return None;
        }
        // A zero component would make 0 * inf a NaN in the slab test.
        let safe = |d: f32| {
            if d.abs() < 1e-30 {
                1e-30f32.copysign(d)
            } else {
                d
            }
        };
        let inv = [1.0 / safe(dir.x), 1.0 / safe(dir.y), 1.0 / safe(dir.z)];
        let ray = BoxRay {
            org: [origin.x, origin.y, origin.z].map(F4::splat),
            inv: inv.map(F4::splat),
            near: [0, 1, 2].map(|k| if inv[k] < 0.0 { 3 + k } else { k }),
            far: [0, 1, 2].map(|k| if inv[k] < 0.0 { k } else { 3 + k }),
        };
        let o = [origin.x, origin.y, origin.z].map(F4::splat);
        let d = [dir.x, dir.y, dir.z].map(F4::splat);
        let mut best = max;
        let mut found = false;
        let stack = &mut *stack.0;
        let mut top = 0;
        let mut code = self.root;
        loop {
            if code & LEAF != 0 {
                let t = hit_block(&self.blocks[(code & !LEAF) as usize], &o, &d);
                if t < best {
                    best = t;
                    found = true;
                }
            } else {
                let node = &self.nodes[code as usize];
                let (t0, mut hit) = ray.enter(node, best);
                if hit != 0 {
                    let first = hit.trailing_zeros() as usize;
                    hit &= hit - 1;
                    if hit == 0 {
                        // One child entered: descend without the stack.
                        code = node.child[first];
                        continue;
                    }
                    let t0 = t0.to_array();
                    let second = hit.trailing_zeros() as usize;
                    hit &= hit - 1;
                    if hit == 0 {
                        // Two (the common case): on with the nearer.
                        let (a, b) = (
                            key(t0[first], node.child[first]),
                            key(t0[second], node.child[second]),
                        );
                        stack[top] = a.max(b);
                        top += 1;
                        code = a.min(b) as u32;
                        continue;
                    }
                    // More: sort them (misses last, as NO_KEY), go on with
                    // the nearest, push the rest farthest first.
                    let mut k: [u64; 4] = std::array::from_fn(|i| {
                        if (hit | 1 << first | 1 << second) >> i & 1 != 0 {
                            key(t0[i], node.child[i])
                        } else {
                            NO_KEY
                        }
                    });
                    for (i, j) in [(0, 1), (2, 3), (0, 2), (1, 3), (1, 2)] {
                        let (lo, hi) = (k[i].min(k[j]), k[i].max(k[j]));
                        k[i] = lo;
                        k[j] = hi;
                    }
                    // A write past the entered ones is overwritten next.
                    for &e in k[1..].iter().rev() {
                        stack[top] = e;
                        top += usize::from(e != NO_KEY);
                    }
                    code = k[0] as u32;
                    continue;
                }
            }
            // Next from the stack, skipping boxes entered beyond the best hit.
            loop {
                if top == 0 {
                    return found.then_some(best);
                }
                top -= 1;
                let e = stack[top];
                if f32::from_bits((e >> 32) as u32) <= best * MARGIN {
                    code = e as u32;
                    break;
                }
            }
        }
    }
}

/// A stack entry: entry distance (f32 bits of a t >= 0, -0 made 0, so
/// that they order like it; high) and child code (low).
#[inline(always)]
fn key(t: f32, code: u32) -> u64 {
    (u64::from(t.to_bits() & 0x7fff_ffff) << 32) | u64::from(code)
}

/// Sorts after every entry (no distance has all bits set).
const NO_KEY: u64 = u64::MAX;

/// Traversal scratch for [`RayMesh::cast`], allocated once per workspace.
pub struct Stack(Box<[u64; STACK]>);

impl Default for Stack {
    fn default() -> Self {
        Stack(Box::new([0; STACK]))
    }
}

impl BoxRay {
    /// Entry distances into a node's four boxes and which of them the ray
    /// enters within `[0, best]` (bits 0-3; never an empty child's).
    #[inline(always)]
    fn enter(&self, node: &Node, best: f32) -> (F4, u32) {
        let b = &node.bounds;
        let slab = |k: usize, bound: usize| (b[bound] - self.org[k]) * self.inv[k];
        let (n, f) = (self.near, self.far);
        let t0 = slab(0, n[0])
            .max(slab(1, n[1]))
            .max(slab(2, n[2]).max(F4::ZERO));
        let t1 = slab(0, f[0])
            .min(slab(1, f[1]))
            .min(slab(2, f[2]).min(F4::splat(best)));
        (t0, t0.cmple(t1 * MARGIN).bitmask())
    }
}

/// Nearest hit among a block's triangles by parry's arithmetic, or +inf.
#[inline(always)]
fn hit_block(b: &Block, o: &[F4; 3], d: &[F4; 3]) -> f32 {
    let dn = dot(&b.n, d);
    let ap = [o[0] - b.a[0], o[1] - b.a[1], o[2] - b.a[2]];
    let t = dot(&ap, &b.n);
    // e = -(dir x ap), with glam's cross.
    let e = [
        -(d[1] * ap[2] - ap[1] * d[2]),
        -(d[2] * ap[0] - ap[2] * d[0]),
        -(d[0] * ap[1] - ap[0] * d[1]),
    ];
    let (ace, abe) = (dot(&b.ac, &e), dot(&b.ab, &e));
    let zero = F4::ZERO;
    // parry negates v or w by the side the ray comes from; times -1 is the
    // same exact negation.
    let neg = t.cmplt(zero);
    let sign = F4::select(neg, F4::NEG_ONE, F4::ONE);
    let (v, w) = (ace * sign, abe * -sign);
    let da = dn.abs();
    // parry's rejections (a NaN passes them, as there).
    let miss = dn.cmpeq(zero)
        | (neg & dn.cmplt(zero))
        | (t.cmpgt(zero) & dn.cmpgt(zero))
        | v.cmplt(zero)
        | v.cmpgt(da)
        | w.cmplt(zero)
        | (v + w).cmpgt(da);
    let toi = t.abs() * (F4::ONE / da);
    // Only finite hits count; a NaN never beats the best so far there either.
    let ok = !miss & toi.cmplt(F4::INFINITY);
    F4::select(ok, toi, F4::INFINITY).min_element()
}
