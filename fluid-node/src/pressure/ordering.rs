//! The numbering of the unknowns: nested dissection into a fixed number of parts, for
//! parallel sweeps whose arithmetic does not depend on the number of threads.

use super::csr::Csr;
use std::ops::Range;

/// Parts have at least this many unknowns: the depth of the dissection grows with the size
/// (2 parts from 2 LEAF_MIN unknowns, 4 from 4 LEAF_MIN, ...), never with the thread count.
pub const LEAF_MIN: usize = 1000;
/// At most 2^MAX_DEPTH = 16 parts (enough for a 16-core machine from 16 000 unknowns on).
pub const MAX_DEPTH: u32 = 4;

/// A node of the dissection tree: a part (leaf) or a separator, with the unknowns of its
/// subtree. The unknowns are numbered [first child's subtree, second child's subtree, own].
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// The unknowns of the subtree (own included, at its end).
    pub sub: Range<usize>,
    /// The node's own unknowns.
    pub own: Range<usize>,
    /// The parent node (None for the root).
    pub parent: Option<usize>,
}

/// The dissection tree, nodes grouped by height (leaves first): the nodes of one height have
/// disjoint subtrees, so a sweep runs them in parallel, height after height (forward) or in
/// reverse (backward). The rows of a node couple only to its subtree and its ancestors.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Parts {
    pub nodes: Vec<Node>,
    /// Nodes of each height: `nodes[levels[h].clone()]`.
    pub levels: Vec<Range<usize>>,
}

impl Parts {
    /// One part holding all n unknowns.
    pub fn whole(n: usize) -> Parts {
        Parts {
            nodes: vec![Node {
                sub: 0..n,
                own: 0..n,
                parent: None,
            }],
            levels: std::iter::once(0..1).collect(),
        }
    }

    /// Parts of leaves (the tasks of the first forward phase).
    pub fn leaves(&self) -> usize {
        self.levels.first().map_or(0, Range::len)
    }

    /// Whether the tree numbers exactly the n unknowns of `a`, and no row of a node has an entry
    /// outside its subtree and its ancestors (what the parallel sweeps rely on).
    pub fn fits(&self, a: &Csr) -> bool {
        let n = a.n();
        let root = self.nodes.last();
        if root.is_none_or(|r| r.sub != (0..n)) || self.levels.iter().map(Range::len).sum::<usize>() != self.nodes.len() {
            return false;
        }
        let mut owner = vec![usize::MAX; n];
        for (v, node) in self.nodes.iter().enumerate() {
            let inside = node.own.end <= n && node.sub.start <= node.own.start && node.own.end == node.sub.end;
            if !inside || node.parent.is_some_and(|p| p <= v || p >= self.nodes.len()) {
                return false;
            }
            owner[node.own.clone()].iter_mut().for_each(|o| *o = v);
        }
        if owner.contains(&usize::MAX) {
            return false;
        }
        self.nodes.iter().enumerate().all(|(v, node)| {
            node.own.clone().all(|i| {
                a.row(i).all(|e| {
                    let c = a.cols()[e] as usize;
                    node.sub.contains(&c) || self.is_ancestor(owner[c], v)
                })
            })
        })
    }

    fn is_ancestor(&self, u: usize, mut v: usize) -> bool {
        while let Some(p) = self.nodes[v].parent {
            if p == u {
                return true;
            }
            v = p;
        }
        false
    }
}

/// The depth of the dissection of n unknowns: a function of n only.
pub fn depth(n: usize) -> u32 {
    let mut d = 0;
    while d < MAX_DEPTH && n >> (d + 1) >= LEAF_MIN {
        d += 1;
    }
    d
}

/// Nested dissection of the unknowns `cand` (particle indices, in cell order) to [`depth`]
/// levels: each cut along the longer extent of its cloud (along y only if periodic in x) at the
/// median coordinate; particles within `reach` / 2 of the cut form the separator, so that no
/// particle of one half is within `reach` (the Laplacian radius: no matrix entry) of one of the
/// other. Returns the unknowns in the tree's numbering, each part in cell order, and the tree.
/// Depends on the positions only, never on threads.
pub fn dissect(cand: &[u32], pos: &[[f64; 2]], reach: f64, periodic_x: bool) -> (Vec<u32>, Parts) {
    let mut order = Vec::with_capacity(cand.len());
    let mut built: Vec<(Node, u32)> = Vec::new();
    let cut = Cut {
        pos,
        half: 0.5 * reach * (1.0 + 1e-6), // a margin over rounding (the tree is checked too)
        periodic_x,
    };
    cut.recurse(cand, depth(cand.len()), &mut order, &mut built);
    // Group by height, keeping the build order within a height; renumber the parents.
    let mut by_height: Vec<usize> = (0..built.len()).collect();
    by_height.sort_by_key(|&v| built[v].1);
    let mut new_of = vec![0; built.len()];
    for (k, &v) in by_height.iter().enumerate() {
        new_of[v] = k;
    }
    let nodes = by_height
        .iter()
        .map(|&v| {
            let node = &built[v].0;
            Node {
                parent: node.parent.map(|p| new_of[p]),
                ..node.clone()
            }
        })
        .collect();
    let top = built.iter().map(|b| b.1).max().unwrap_or(0);
    let levels = (0..=top)
        .map(|h| {
            let lo = by_height.iter().take_while(|&&v| built[v].1 < h).count();
            lo..lo + by_height.iter().filter(|&&v| built[v].1 == h).count()
        })
        .collect();
    (order, Parts { nodes, levels })
}

struct Cut<'a> {
    pos: &'a [[f64; 2]],
    half: f64,
    periodic_x: bool,
}

impl Cut<'_> {
    /// Number `cand` from `order.len()` on as a subtree of `depth` more levels; returns the
    /// index (in `built`, post-order) of its root and its height. Parents are set by the caller.
    fn recurse(&self, cand: &[u32], depth: u32, order: &mut Vec<u32>, built: &mut Vec<(Node, u32)>) -> (usize, u32) {
        let start = order.len();
        let split = if depth > 0 { self.split(cand) } else { None };
        let Some((h0, h1, sep)) = split else {
            order.extend_from_slice(cand);
            let node = Node {
                sub: start..order.len(),
                own: start..order.len(),
                parent: None,
            };
            built.push((node, 0));
            return (built.len() - 1, 0);
        };
        let (c0, t0) = self.recurse(&h0, depth - 1, order, built);
        let (c1, t1) = self.recurse(&h1, depth - 1, order, built);
        let own = order.len()..order.len() + sep.len();
        order.extend_from_slice(&sep);
        let node = Node {
            sub: start..order.len(),
            own,
            parent: None,
        };
        let height = 1 + t0.max(t1);
        built.push((node, height));
        let me = built.len() - 1;
        built[c0].0.parent = Some(me);
        built[c1].0.parent = Some(me);
        (me, height)
    }

    /// The two halves and the separator of `cand` (each in the order of `cand`), or None if a
    /// half would be empty.
    fn split(&self, cand: &[u32]) -> Option<(Vec<u32>, Vec<u32>, Vec<u32>)> {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &i in cand {
            let p = self.pos[i as usize];
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let axis = if !self.periodic_x && hi[0] - lo[0] > hi[1] - lo[1] {
            0
        } else {
            1
        };
        let mut c: Vec<f64> = cand.iter().map(|&i| self.pos[i as usize][axis]).collect();
        let mid = c.len() / 2;
        let (_, &mut cut, _) = c.select_nth_unstable_by(mid, f64::total_cmp);
        let (mut h0, mut h1, mut sep) = (Vec::new(), Vec::new(), Vec::new());
        for &i in cand {
            let x = self.pos[i as usize][axis];
            if x <= cut - self.half {
                h0.push(i);
            } else if x >= cut + self.half {
                h1.push(i);
            } else {
                sep.push(i);
            }
        }
        (!h0.is_empty() && !h1.is_empty()).then_some((h0, h1, sep))
    }
}
