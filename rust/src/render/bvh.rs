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
use parry3d::math::Vec3;

/// Four f32 lanes; element-wise loops that LLVM turns into SSE/NEON.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(16))]
pub(super) struct F4(pub(super) [f32; 4]);

macro_rules! lanes {
    ($a:expr, $b:expr, |$x:ident, $y:ident| $e:expr) => {{
        let (a, b) = ($a.0, $b.0);
        F4(std::array::from_fn(|i| {
            let ($x, $y) = (a[i], b[i]);
            $e
        }))
    }};
}

impl F4 {
    #[inline(always)]
    fn splat(v: f32) -> Self {
        F4([v; 4])
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        lanes!(self, o, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        lanes!(self, o, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        lanes!(self, o, |x, y| x * y)
    }
    #[inline(always)]
    fn neg(self) -> Self {
        F4(self.0.map(|x| -x))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        lanes!(self, o, |x, y| if x > y { x } else { y })
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        lanes!(self, o, |x, y| if x < y { x } else { y })
    }
    /// `self[i] <= o[i]` as 1.0, else 0.0.
    #[inline(always)]
    fn le(self, o: Self) -> Self {
        lanes!(self, o, |x, y| if x <= y { 1.0 } else { 0.0 })
    }
}

/// Dot product of SoA vectors, in glam's order: (x x' + y y') + z z'.
#[inline(always)]
fn dot(a: &[F4; 3], b: &[F4; 3]) -> F4 {
    a[0].mul(b[0]).add(a[1].mul(b[1])).add(a[2].mul(b[2]))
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
}

/// A ray prepared for box tests: origin, unit direction, inverse direction
/// and, per axis, which bound is the near one.
struct BoxRay {
    org: [F4; 3],
    inv: [F4; 3],
    near: [usize; 3],
}

impl RayMesh {
    /// Builds the BVH; `indices` must index into `vertices`.
    pub fn new(vertices: &[Vec3], indices: &[[u32; 3]]) -> Self {
        let tris: Vec<[Vec3; 3]> = indices
            .iter()
            .map(|t| t.map(|i| vertices[i as usize]))
            .collect();
        super::bvh_build::build(&tris)
    }

    pub fn triangles(&self) -> usize {
        self.triangles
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
        let safe = |d: f32| if d.abs() < 1e-30 { 1e-30f32.copysign(d) } else { d };
        let inv = [1.0 / safe(dir.x), 1.0 / safe(dir.y), 1.0 / safe(dir.z)];
        let ray = BoxRay {
            org: [origin.x, origin.y, origin.z].map(F4::splat),
            inv: inv.map(F4::splat),
            near: [0, 1, 2].map(|k| if inv[k] < 0.0 { 3 + k } else { k }),
        };
        let o = [origin.x, origin.y, origin.z].map(F4::splat);
        let d = [dir.x, dir.y, dir.z].map(F4::splat);
        let mut best = max;
        let mut found = false;
        let stack = &mut *stack.0;
        stack[0] = key(0.0, self.root);
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let entry = stack[top];
            let code = entry as u32;
            if f32::from_bits((entry >> 32) as u32) > best * MARGIN {
                continue;
            }
            if code & LEAF != 0 {
                let t = hit_block(&self.blocks[(code & !LEAF) as usize], &o, &d);
                if t < best {
                    best = t;
                    found = true;
                }
                continue;
            }
            let node = &self.nodes[code as usize];
            let (t0, hit) = ray.enter(node, best);
            // Children entered sort first, nearest first (t0 >= 0, so its
            // bits order like it); the rest sort last as u32::MAX.
            let mut k: [u64; 4] = std::array::from_fn(|i| {
                let t = if hit.0[i] != 0.0 { t0.0[i].to_bits() } else { u32::MAX };
                (u64::from(t) << 32) | u64::from(node.child[i])
            });
            for (i, j) in [(0, 1), (2, 3), (0, 2), (1, 3), (1, 2)] {
                let (lo, hi) = (k[i].min(k[j]), k[i].max(k[j]));
                k[i] = lo;
                k[j] = hi;
            }
            // Farthest first, so that the nearest pops next; a write past
            // the entered ones is overwritten by the next push.
            for &e in k.iter().rev() {
                stack[top] = e;
                top += usize::from(e >> 32 != u64::from(u32::MAX));
            }
        }
        found.then_some(best)
    }
}

/// A stack entry: entry distance (bits, high) and child code (low).
#[inline(always)]
fn key(t: f32, code: u32) -> u64 {
    (u64::from(t.to_bits()) << 32) | u64::from(code)
}

/// Traversal scratch for [`RayMesh::cast`], allocated once per workspace.
pub struct Stack(Box<[u64; STACK]>);

impl Default for Stack {
    fn default() -> Self {
        Stack(Box::new([0; STACK]))
    }
}

impl BoxRay {
    /// Entry distances into a node's four boxes and which of them the ray
    /// enters within `[0, best]` (lanes 1.0, others 0.0).
    #[inline(always)]
    fn enter(&self, node: &Node, best: f32) -> (F4, F4) {
        let b = &node.bounds;
        let slab = |k: usize, bound: usize| b[bound].sub(self.org[k]).mul(self.inv[k]);
        let far = |k: usize| if self.near[k] < 3 { k + 3 } else { k };
        let t0 = slab(0, self.near[0])
            .max(slab(1, self.near[1]))
            .max(slab(2, self.near[2]).max(F4::splat(0.0)));
        let t1 = slab(0, far(0))
            .min(slab(1, far(1)))
            .min(slab(2, far(2)).min(F4::splat(best)));
        (t0, t0.le(t1.mul(F4::splat(MARGIN))))
    }
}

/// Nearest hit among a block's triangles by parry's arithmetic, or +inf.
#[inline(always)]
fn hit_block(b: &Block, o: &[F4; 3], d: &[F4; 3]) -> f32 {
    let dn = dot(&b.n, d);
    let ap = [o[0].sub(b.a[0]), o[1].sub(b.a[1]), o[2].sub(b.a[2])];
    let t = dot(&ap, &b.n);
    // e = -(dir x ap), with glam's cross.
    let e = [
        d[1].mul(ap[2]).sub(ap[1].mul(d[2])).neg(),
        d[2].mul(ap[0]).sub(ap[2].mul(d[0])).neg(),
        d[0].mul(ap[1]).sub(ap[0].mul(d[1])).neg(),
    ];
    let (ace, abe) = (dot(&b.ac, &e), dot(&b.ab, &e));
    let toi: [f32; WIDTH] = std::array::from_fn(|i| {
        let (dn, t) = (dn.0[i], t.0[i]);
        let (v, w) = if t < 0.0 {
            (-ace.0[i], abe.0[i])
        } else {
            (ace.0[i], -abe.0[i])
        };
        let da = dn.abs();
        // parry's rejections, in its order of logic (NaN passes them).
        let miss = dn == 0.0
            || (t < 0.0 && dn < 0.0)
            || (t > 0.0 && dn > 0.0)
            || v < 0.0
            || v > da
            || w < 0.0
            || v + w > da;
        let toi = t.abs() * (1.0 / da);
        // NaN never wins a comparison with the best so far, like parry's.
        if miss || toi.is_nan() {
            f32::INFINITY
        } else {
            toi
        }
    });
    toi[0].min(toi[1]).min(toi[2].min(toi[3]))
}
