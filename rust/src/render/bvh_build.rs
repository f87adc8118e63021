//! Builds a [`RayMesh`]: a binary BVH by binned surface-area heuristic,
//! collapsed to four children per node, leaves of at most four triangles.
use parry3d::math::Vec3;

use super::bvh::{Block, Node, RayMesh, EMPTY, F4, LEAF, SAH_DEPTH, WIDTH};

const BINS: usize = 16;

#[derive(Clone, Copy)]
struct Aabb {
    lo: Vec3,
    hi: Vec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        lo: Vec3::splat(f32::INFINITY),
        hi: Vec3::splat(f32::NEG_INFINITY),
    };
    fn grow(&mut self, o: &Aabb) {
        self.lo = self.lo.min(o.lo);
        self.hi = self.hi.max(o.hi);
    }
    fn area(&self) -> f32 {
        let e = (self.hi - self.lo).max(Vec3::ZERO);
        e.x * e.y + e.y * e.z + e.z * e.x
    }
}

/// A binary node: children, or a leaf's range of `order`.
struct Binary {
    bounds: Aabb,
    kids: Option<(usize, usize)>,
    start: usize,
    count: usize,
}

struct Builder<'a> {
    tris: &'a [[Vec3; 3]],
    boxes: Vec<Aabb>,
    centres: Vec<Vec3>,
    order: Vec<usize>,
    nodes: Vec<Binary>,
}

/// The BVH, and the triangles' order in its leaves.
pub fn build(tris: &[[Vec3; 3]]) -> (RayMesh, Vec<usize>) {
    let boxes: Vec<Aabb> = tris
        .iter()
        .map(|t| Aabb {
            lo: t[0].min(t[1]).min(t[2]),
            hi: t[0].max(t[1]).max(t[2]),
        })
        .collect();
    let mut b = Builder {
        tris,
        centres: boxes.iter().map(|a| (a.lo + a.hi) * 0.5).collect(),
        boxes,
        order: (0..tris.len()).collect(),
        nodes: Vec::new(),
    };
    let mut out = RayMesh {
        nodes: Vec::new(),
        blocks: Vec::new(),
        root: EMPTY,
        triangles: tris.len(),
        cover: Vec::new(),
        raster: Default::default(),
    };
    if !tris.is_empty() {
        let root = b.split(0, tris.len(), 0);
        out.root = b.collapse(root, &mut out);
        out.cover = cover(&out, out.root, 1, pad(b.nodes[root].bounds));
    }
    (out, b.order)
}

/// The boxes `levels` below `code` (its own, `bounds`, at a leaf).
fn cover(mesh: &RayMesh, code: u32, levels: usize, bounds: Aabb) -> Vec<[Vec3; 2]> {
    if levels == 0 || code & LEAF != 0 {
        return vec![[bounds.lo, bounds.hi]];
    }
    let node = &mesh.nodes[code as usize];
    let mut out = Vec::new();
    for j in 0..4 {
        if node.child[j] == EMPTY {
            continue;
        }
        let b = &node.bounds;
        let lo = Vec3::new(b[0][j], b[1][j], b[2][j]);
        let hi = Vec3::new(b[3][j], b[4][j], b[5][j]);
        out.extend(cover(mesh, node.child[j], levels - 1, Aabb { lo, hi }));
    }
    out
}

impl Builder<'_> {
    fn bounds(&self, start: usize, count: usize) -> Aabb {
        let mut a = Aabb::EMPTY;
        for &i in &self.order[start..start + count] {
            a.grow(&self.boxes[i]);
        }
        a
    }

    /// Splits `order[start..start + count]` and returns its node.
    fn split(&mut self, start: usize, count: usize, depth: usize) -> usize {
        let bounds = self.bounds(start, count);
        let node = self.nodes.len();
        self.nodes.push(Binary {
            bounds,
            kids: None,
            start,
            count,
        });
        if count <= WIDTH {
            return node;
        }
        let mid = match (depth < SAH_DEPTH)
            .then(|| self.sah(start, count))
            .flatten()
        {
            Some(m) => m,
            None => self.median(start, count),
        };
        let left = self.split(start, mid - start, depth + 1);
        let right = self.split(mid, start + count - mid, depth + 1);
        self.nodes[node].kids = Some((left, right));
        node
    }

    /// Binned SAH over the three axes; the split index, or `None` if the
    /// centres cannot be told apart.
    fn sah(&mut self, start: usize, count: usize) -> Option<usize> {
        let range = &self.order[start..start + count];
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for &i in range {
            lo = lo.min(self.centres[i]);
            hi = hi.max(self.centres[i]);
        }
        let mut best: Option<(f32, usize, usize)> = None;
        for axis in 0..3 {
            let (a, b) = (lo[axis], hi[axis]);
            if b <= a {
                continue;
            }
            let scale = BINS as f32 / (b - a);
            let bin = |c: Vec3| (((c[axis] - a) * scale) as usize).min(BINS - 1);
            let mut boxes = [Aabb::EMPTY; BINS];
            let mut counts = [0usize; BINS];
            for &i in range {
                let k = bin(self.centres[i]);
                boxes[k].grow(&self.boxes[i]);
                counts[k] += 1;
            }
            // Sweep from the right, then from the left.
            let mut right = [0.0f32; BINS];
            let (mut acc, mut n) = (Aabb::EMPTY, 0);
            for k in (1..BINS).rev() {
                acc.grow(&boxes[k]);
                n += counts[k];
                right[k] = acc.area() * n as f32;
            }
            let (mut acc, mut n) = (Aabb::EMPTY, 0);
            for k in 0..BINS - 1 {
                acc.grow(&boxes[k]);
                n += counts[k];
                if n == 0 || n == count {
                    continue;
                }
                let cost = acc.area() * n as f32 + right[k + 1];
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, axis, k));
                }
            }
        }
        let (_, axis, k) = best?;
        let (a, scale) = (lo[axis], BINS as f32 / (hi[axis] - lo[axis]));
        let bin = |c: Vec3| (((c[axis] - a) * scale) as usize).min(BINS - 1);
        let range = &mut self.order[start..start + count];
        let mut mid = 0;
        for j in 0..count {
            if bin(self.centres[range[j]]) <= k {
                range.swap(j, mid);
                mid += 1;
            }
        }
        (mid > 0 && mid < count).then_some(start + mid)
    }

    /// Halves the range along its widest axis of centres.
    fn median(&mut self, start: usize, count: usize) -> usize {
        let ext = self.bounds(start, count);
        let e = ext.hi - ext.lo;
        let axis = if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        };
        let centres = &self.centres;
        let mid = count / 2;
        self.order[start..start + count]
            .select_nth_unstable_by(mid, |&i, &j| centres[i][axis].total_cmp(&centres[j][axis]));
        start + mid
    }

    /// Emits binary node `b` and its subtree as 4-wide nodes; its code.
    fn collapse(&self, b: usize, out: &mut RayMesh) -> u32 {
        let node = &self.nodes[b];
        let Some((l, r)) = node.kids else {
            return LEAF | self.leaf(node.start, node.count, out);
        };
        // Open the widest inner child until there are four.
        let mut kids = vec![l, r];
        while kids.len() < 4 {
            let open = kids
                .iter()
                .enumerate()
                .filter(|(_, &k)| self.nodes[k].kids.is_some())
                .max_by(|a, b| {
                    let area = |k: usize| self.nodes[k].bounds.area();
                    area(*a.1).total_cmp(&area(*b.1))
                })
                .map(|(i, _)| i);
            let Some(i) = open else { break };
            let (a, c) = self.nodes[kids[i]].kids.expect("inner");
            kids[i] = a;
            kids.push(c);
        }
        let index = out.nodes.len();
        out.nodes.push(Node {
            bounds: Default::default(),
            child: [EMPTY; 4],
        });
        let mut bounds = [
            [f32::INFINITY; 4],
            [f32::INFINITY; 4],
            [f32::INFINITY; 4],
            [f32::NEG_INFINITY; 4],
            [f32::NEG_INFINITY; 4],
            [f32::NEG_INFINITY; 4],
        ];
        let mut child = [EMPTY; 4];
        for (j, &k) in kids.iter().enumerate() {
            let a = pad(self.nodes[k].bounds);
            for axis in 0..3 {
                bounds[axis][j] = a.lo[axis];
                bounds[3 + axis][j] = a.hi[axis];
            }
            child[j] = self.collapse(k, out);
        }
        let n = &mut out.nodes[index];
        n.bounds = bounds.map(F4::from_array);
        n.child = child;
        index as u32
    }

    /// One block of the leaf's triangles; its index.
    fn leaf(&self, start: usize, count: usize, out: &mut RayMesh) -> u32 {
        let mut block = Block::default();
        for (lane, &i) in self.order[start..start + count].iter().enumerate() {
            let [a, b, c] = self.tris[i];
            // The very expressions parry evaluates per test.
            let (ab, ac) = (b - a, c - a);
            let n = ab.cross(ac);
            for k in 0..3 {
                block.a[k][lane] = a[k];
                block.ab[k][lane] = ab[k];
                block.ac[k][lane] = ac[k];
                block.n[k][lane] = n[k];
            }
        }
        out.blocks.push(block);
        (out.blocks.len() - 1) as u32
    }
}

/// Bounds grown past f32 rounding of the box test: a relative 1e-6 of the
/// largest coordinate, and at least 1e-9.
fn pad(a: Aabb) -> Aabb {
    let m = a.lo.abs().max(a.hi.abs()).max_element();
    let eps = Vec3::splat(m * 1e-6 + 1e-9);
    Aabb {
        lo: a.lo - eps,
        hi: a.hi + eps,
    }
}
