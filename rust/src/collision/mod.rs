//! Self-collision of a hand model: which link pairs are checked, and their
//! true signed distances (negative = penetration depth) with witness points
//! so that solvers get gradients through `point_jacobian`.
mod object;
mod safe;
mod segment;

use nalgebra::Vector3;

pub use object::{Kind, Object, Separation};
pub use safe::{SafetyOptions, SafetyWorkspace};
pub use segment::closest_points as segment_closest_points;

use crate::kinematics::Data;
use crate::model::HandModel;
use object::{lower_bound, separation, Posed};

/// Which link pairs are exempt from checking.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionOptions {
    /// Links joined by at most this many moving joints are never checked
    /// (parent/child, and the joint-sharing shapes around a knuckle).
    pub neighbour_joints: usize,
    /// Also exempt pairs already closer than `touching_distance` at the
    /// zero pose (clamped into limits): they overlap by design.
    pub allow_touching_at_zero: bool,
    pub touching_distance: f64,
    /// Extra exempt pairs by link name.
    pub allowed: Vec<(String, String)>,
}

impl Default for CollisionOptions {
    fn default() -> Self {
        CollisionOptions {
            neighbour_joints: 2,
            allow_touching_at_zero: true,
            touching_distance: 0.0,
            allowed: Vec::new(),
        }
    }
}

/// One checked pair of collision objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pair {
    pub a: usize,
    pub b: usize,
}

/// Distance of one checked pair, from [`SelfCollision::distances`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairDistance {
    pub pair: usize,
    pub sep: Separation,
}

/// Built once from a model; immutable, shareable across threads.
#[derive(Clone)]
pub struct SelfCollision {
    pub objects: Vec<Object>,
    pub pairs: Vec<Pair>,
    /// Exempt link pairs (sorted link indices, each pair once).
    pub allowed: Vec<(usize, usize)>,
    link_names: Vec<String>,
}

/// Per-thread scratch: world poses of every object.
#[derive(Debug, Clone)]
pub struct CollisionWorkspace {
    posed: Vec<Posed>,
    bounds: Vec<f64>,
}

impl SelfCollision {
    pub fn new(model: &HandModel) -> crate::Result<Self> {
        Self::with_options(model, &CollisionOptions::default())
    }

    pub fn with_options(model: &HandModel, opts: &CollisionOptions) -> crate::Result<Self> {
        let mut objects = Vec::new();
        for (l, link) in model.links.iter().enumerate() {
            objects.extend(link.collision.iter().map(|s| Object::new(l, s)));
        }
        let mut extra = Vec::with_capacity(opts.allowed.len());
        for (a, b) in &opts.allowed {
            let (a, b) = (model.link_index(a)?, model.link_index(b)?);
            extra.push((a.min(b), a.max(b)));
        }
        let mut q0 = vec![0.0; model.dof()];
        model.clamp(&mut q0);
        let mut data = Data::new(model);
        model.forward(&q0, &mut data);

        let mut sc = SelfCollision {
            objects,
            pairs: Vec::new(),
            allowed: Vec::new(),
            link_names: model.links.iter().map(|l| l.name.clone()).collect(),
        };
        let mut ws = sc.workspace();
        sc.pose(&data, &mut ws);
        let n_links = model.links.len();
        for la in 0..n_links {
            for lb in la + 1..n_links {
                let objs_a: Vec<usize> = sc.objects_of(la).collect();
                let objs_b: Vec<usize> = sc.objects_of(lb).collect();
                if objs_a.is_empty() || objs_b.is_empty() {
                    continue;
                }
                let near = moving_joints_between(model, la, lb) <= opts.neighbour_joints;
                let touching = opts.allow_touching_at_zero
                    && objs_a.iter().any(|&a| {
                        objs_b
                            .iter()
                            .any(|&b| sc.exact(a, b, &ws).distance < opts.touching_distance)
                    });
                if near || touching || extra.contains(&(la, lb)) {
                    sc.allowed.push((la, lb));
                    continue;
                }
                for &a in &objs_a {
                    for &b in &objs_b {
                        sc.pairs.push(Pair { a, b });
                    }
                }
            }
        }
        Ok(sc)
    }

    fn objects_of(&self, link: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.objects.len()).filter(move |&o| self.objects[o].link == link)
    }

    pub fn workspace(&self) -> CollisionWorkspace {
        CollisionWorkspace {
            posed: vec![
                Posed {
                    pose: nalgebra::Isometry3::identity(),
                    centre: Vector3::zeros(),
                };
                self.objects.len()
            ],
            bounds: vec![0.0; self.pairs.len()],
        }
    }

    /// Link indices of a checked pair.
    pub fn pair_links(&self, pair: usize) -> (usize, usize) {
        let p = self.pairs[pair];
        (self.objects[p.a].link, self.objects[p.b].link)
    }

    /// Link names of a checked pair.
    pub fn pair_names(&self, pair: usize) -> (&str, &str) {
        let (a, b) = self.pair_links(pair);
        (&self.link_names[a], &self.link_names[b])
    }

    /// Poses every object from link poses (after `HandModel::forward`).
    pub fn pose(&self, data: &Data, ws: &mut CollisionWorkspace) {
        for (o, p) in self.objects.iter().zip(ws.posed.iter_mut()) {
            *p = Posed::new(o, &data.poses[o.link]);
        }
    }

    /// Re-poses the listed objects only (the others keep their poses).
    pub fn pose_objects(&self, data: &Data, objects: &[usize], ws: &mut CollisionWorkspace) {
        for &o in objects {
            let obj = &self.objects[o];
            ws.posed[o] = Posed::new(obj, &data.poses[obj.link]);
        }
    }

    fn exact(&self, a: usize, b: usize, ws: &CollisionWorkspace) -> Separation {
        separation(
            &self.objects[a],
            &ws.posed[a],
            &self.objects[b],
            &ws.posed[b],
        )
    }

    /// Exact separation of one pair (objects posed by [`Self::pose`]).
    pub fn pair_separation(&self, pair: usize, ws: &CollisionWorkspace) -> Separation {
        let p = self.pairs[pair];
        self.exact(p.a, p.b, ws)
    }

    /// A cheap lower bound on one pair's distance (objects posed).
    pub fn bound(&self, pair: usize, ws: &CollisionWorkspace) -> f64 {
        let p = self.pairs[pair];
        let (a, b) = (&self.objects[p.a], &self.objects[p.b]);
        lower_bound(a, &ws.posed[p.a], b, &ws.posed[p.b])
    }

    /// Appends every pair (of those `filter` accepts) closer than `cutoff`,
    /// with exact separations. Objects must be posed.
    pub fn distances(
        &self,
        ws: &CollisionWorkspace,
        cutoff: f64,
        mut filter: impl FnMut(usize) -> bool,
        out: &mut Vec<PairDistance>,
    ) {
        for pair in 0..self.pairs.len() {
            if !filter(pair) || self.bound(pair, ws) >= cutoff {
                continue;
            }
            let sep = self.pair_separation(pair, ws);
            if sep.distance < cutoff {
                out.push(PairDistance { pair, sep });
            }
        }
    }

    /// Like [`Self::distances`] over the listed pair indices only.
    pub fn distances_of(
        &self,
        ws: &CollisionWorkspace,
        cutoff: f64,
        pairs: &[usize],
        out: &mut Vec<PairDistance>,
    ) {
        for &pair in pairs {
            if self.bound(pair, ws) >= cutoff {
                continue;
            }
            let sep = self.pair_separation(pair, ws);
            if sep.distance < cutoff {
                out.push(PairDistance { pair, sep });
            }
        }
    }

    /// Smallest signed distance over all checked pairs (`inf` if none) and
    /// the pair that attains it. Objects must be posed.
    pub fn min_distance(&self, ws: &mut CollisionWorkspace) -> (f64, Option<usize>) {
        // Start from the most promising pair so the bound prunes the rest.
        let mut first = None;
        let mut lowest = f64::INFINITY;
        for pair in 0..self.pairs.len() {
            let b = self.bound(pair, ws);
            ws.bounds[pair] = b;
            if b < lowest {
                lowest = b;
                first = Some(pair);
            }
        }
        let Some(first) = first else {
            return (f64::INFINITY, None);
        };
        let mut best = (self.pair_separation(first, ws).distance, Some(first));
        for pair in 0..self.pairs.len() {
            if ws.bounds[pair] >= best.0 || pair == first {
                continue;
            }
            let d = self.pair_separation(pair, ws).distance;
            if d < best.0 {
                best = (d, Some(pair));
            }
        }
        best
    }

    /// Forward kinematics, posing and [`Self::min_distance`] in one call.
    pub fn min_distance_at(
        &self,
        model: &HandModel,
        q: &[f64],
        data: &mut Data,
        ws: &mut CollisionWorkspace,
    ) -> f64 {
        model.forward(q, data);
        self.pose(data, ws);
        self.min_distance(ws).0
    }
}

/// Number of moving joints on the tree path between two links.
fn moving_joints_between(model: &HandModel, a: usize, b: usize) -> usize {
    let (ca, cb) = (&model.chains[a], &model.chains[b]);
    let common = ca.iter().zip(cb).take_while(|(x, y)| x == y).count();
    ca.len() + cb.len() - 2 * common
}

#[cfg(test)]
mod tests;
