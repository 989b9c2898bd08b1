//! The hexadeca-tree: build from wavelet coefficients, prune bottom-up, breadth-first order.
//!
//! Paper section 4.1.1; the normative description is `formats/lfw.md` §5.
//!
//! A node is a pair (level `l`, translation `t`), with `t` on the level-`l`
//! low grid ([`Layout::grid`]). Level `L` ([`Layout::levels`]) holds the
//! single root, which also carries the DC (scaling) coefficient of every
//! channel; level 1 holds the leaves. Node `(l, t)` holds, for each channel,
//! the detail coefficients of the Mallat layout at positions
//! `t_k + (s_k ? grid_l[k] : 0)` for every nonzero subband mask `s` over the
//! axes split at level `l`, skipping positions that do not exist (the high
//! band is one shorter than the low band on odd lengths). Its children are
//! the level-`l-1` nodes `t'` with `t'_k ∈ {2 t_k, 2 t_k + 1}` on split axes
//! that exist on the level-`l-1` grid.
//!
//! Masks use one bit per axis: **axis `k` is bit `3 - k`** of a 4-bit
//! number, so axis 0 (`x1`) is the most significant. A subband `s` and a
//! child slot `c` are such 4-bit numbers (lfw §5.1).

use rayon::prelude::*;

/// Most levels a field can have (axes are below 2^40 samples).
pub const MAX_LEVELS: usize = 40;

/// Bit of axis `k` in a subband or child-slot mask (lfw §5.1).
#[inline]
pub const fn axis_bit(k: usize) -> u8 {
    1 << (3 - k)
}

/// The shape of the pyramid for one set of dims: the low grid of every level
/// and which axes each level splits.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    dims: [usize; 4],
    /// `grids[l]` = low dims after `l` levels; `grids[0] == dims`.
    grids: Vec<[usize; 4]>,
}

impl Layout {
    /// The layout of a field of `dims` (every axis >= 1): each level halves
    /// (rounding up) every axis longer than 1, until all are 1.
    pub fn new(dims: [usize; 4]) -> Layout {
        let mut grids = vec![dims];
        let mut g = dims;
        while g.iter().any(|&n| n > 1) {
            for n in g.iter_mut() {
                *n = n.div_ceil(2);
            }
            grids.push(g);
        }
        Layout { dims, grids }
    }

    /// Samples per axis.
    pub fn dims(&self) -> [usize; 4] {
        self.dims
    }

    /// Number of levels `L` (0 for a single sample): the root's level.
    pub fn levels(&self) -> usize {
        self.grids.len() - 1
    }

    /// Low grid after `l` levels (`l = 0` is the full field).
    #[inline]
    pub fn grid(&self, l: usize) -> [usize; 4] {
        self.grids[l]
    }

    /// Axes split at level `l >= 1`, as a mask (bit `3 - k` for axis `k`); 0 for `l = 0`.
    #[inline]
    pub fn split_mask(&self, l: usize) -> u8 {
        if l == 0 || l > self.levels() {
            return 0;
        }
        let p = self.grids[l - 1];
        (0..4).filter(|&k| p[k] > 1).fold(0, |m, k| m | axis_bit(k))
    }

    /// Number of nodes of level `l` in the full (unpruned) tree.
    pub fn grid_nodes(&self, l: usize) -> u64 {
        self.grids[l].iter().map(|&n| n as u64).product()
    }

    /// Nodes of the full tree, over all levels `1..=L` (and 1 for `L = 0`).
    pub fn full_nodes(&self) -> u64 {
        if self.levels() == 0 {
            return 1;
        }
        (1..=self.levels()).map(|l| self.grid_nodes(l)).sum()
    }

    /// Mask of the axes on which node `t` of level `l` has a high-band
    /// coefficient (so the subbands it holds are the nonzero subsets of it).
    #[inline]
    pub fn high_mask(&self, l: usize, t: [usize; 4]) -> u8 {
        if l == 0 {
            return 0;
        }
        let (p, g) = (self.grids[l - 1], self.grids[l]);
        (0..4)
            .filter(|&k| t[k] < p[k] - g[k])
            .fold(0, |m, k| m | axis_bit(k))
    }

    /// Mask of the child slots of node `t` of level `l` that exist on the
    /// level-`l-1` grid (bit `c` for slot `c`). 0 at level 1 and below.
    #[inline]
    pub fn child_slots(&self, l: usize, t: [usize; 4]) -> u16 {
        if l <= 1 {
            return 0;
        }
        let split = self.split_mask(l);
        let p = self.grids[l - 1];
        let mut slots = 0u16;
        for c in 0..16u8 {
            if c & !split != 0 {
                continue;
            }
            let fits = (0..4).all(|k| {
                split & axis_bit(k) == 0 || 2 * t[k] + usize::from(c & axis_bit(k) != 0) < p[k]
            });
            if fits {
                slots |= 1 << c;
            }
        }
        slots
    }

    /// Position of child slot `c` of node `t` (no existence check).
    #[inline]
    pub fn child(&self, l: usize, t: [usize; 4], c: u8) -> [usize; 4] {
        let split = self.split_mask(l);
        let mut u = t;
        for k in 0..4 {
            if split & axis_bit(k) != 0 {
                u[k] = 2 * t[k] + usize::from(c & axis_bit(k) != 0);
            }
        }
        u
    }

    /// Linear index (C order) in the full field of the coefficient of node
    /// `t` of level `l`, subband `s` (`s = 0` at the root is the DC).
    #[inline]
    pub fn coef_index(&self, l: usize, t: [usize; 4], s: u8) -> usize {
        let g = self.grids[l];
        let d = self.dims;
        let mut p = [0usize; 4];
        for k in 0..4 {
            p[k] = t[k] + if s & axis_bit(k) != 0 { g[k] } else { 0 };
        }
        ((p[0] * d[1] + p[1]) * d[2] + p[2]) * d[3] + p[3]
    }
}

/// The set of subbands (bit `s` for subband `s`, including 0) that are
/// subsets of the axis mask `hx`.
#[inline]
pub fn subbands(hx: u8) -> u16 {
    (0..16u8)
        .filter(|&s| s & !hx == 0)
        .fold(0, |m, s| m | 1 << s)
}

/// C-order linear index of `t` on a grid.
#[inline]
pub fn ravel(t: [usize; 4], g: [usize; 4]) -> u64 {
    (((t[0] * g[1] + t[1]) * g[2] + t[2]) * g[3] + t[3]) as u64
}

/// Inverse of [`ravel`].
#[inline]
pub fn unravel(i: u64, g: [usize; 4]) -> [usize; 4] {
    let mut i = i as usize;
    let t3 = i % g[3];
    i /= g[3];
    let t2 = i % g[2];
    i /= g[2];
    let t1 = i % g[1];
    [i / g[1], t1, t2, t3]
}

/// The kept nodes of one level, in stream order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LevelNodes {
    /// The level (`L` for the root, 1 for the leaves).
    pub level: usize,
    /// Linear index ([`ravel`]) of each node on the level grid, in stream order.
    pub nodes: Vec<u64>,
    /// Child mask of each node (bit `c` set when child slot `c` is kept).
    pub masks: Vec<u16>,
}

/// A pruned tree in breadth-first order: the root's level first.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Pruned {
    /// One entry per level that has kept nodes, root level first
    /// (`levels[0].level == L`).
    pub levels: Vec<LevelNodes>,
    /// Nodes of the full tree.
    pub full_nodes: u64,
    /// Nodes kept after pruning.
    pub kept_nodes: u64,
}

/// Builds the tree of the quantised coefficient planes (one per channel,
/// each in the Mallat layout of `layout`), prunes it bottom-up and orders it
/// breadth-first (lfw §5.3).
///
/// A node is kept when one of its coefficients is nonzero or one of its
/// children is kept (so all-zero leaves go, repeatedly, paper 4.1.1); the
/// root is always kept. Within a level, nodes follow their parents' order,
/// and the children of one parent follow their slot number: a Z-order
/// (Morton order, axis `x1` most significant) over the level grid.
pub fn build(layout: &Layout, planes: &[&[i32]]) -> Pruned {
    let levels = layout.levels();
    // keep[l] for l in 1..=L (index 0 unused); computed from the leaves up.
    let mut keep: Vec<Vec<bool>> = vec![Vec::new(); levels + 1];
    for l in 1..=levels {
        let g = layout.grid(l);
        let n = layout.grid_nodes(l) as usize;
        let mut k = vec![false; n];
        let below = if l > 1 { Some(&keep[l - 1]) } else { None };
        k.par_chunks_mut(4096).enumerate().for_each(|(ci, chunk)| {
            for (j, out) in chunk.iter_mut().enumerate() {
                let t = unravel((ci * 4096 + j) as u64, g);
                *out = l == levels
                    || node_nonzero(layout, planes, l, t)
                    || below.is_some_and(|b| {
                        let slots = layout.child_slots(l, t);
                        let pg = layout.grid(l - 1);
                        (0..16u8)
                            .filter(|&c| slots & (1 << c) != 0)
                            .any(|c| b[ravel(layout.child(l, t, c), pg) as usize])
                    });
            }
        });
        keep[l] = k;
    }
    let mut out = Pruned {
        levels: Vec::new(),
        full_nodes: layout.full_nodes(),
        kept_nodes: 0,
    };
    // Breadth-first from the root.
    let mut cur = vec![0u64];
    let mut l = levels;
    loop {
        let g = layout.grid(l);
        let (masks, next): (Vec<u16>, Vec<u64>) = if l >= 2 {
            let pg = layout.grid(l - 1);
            let kb = &keep[l - 1];
            let parts: Vec<(Vec<u16>, Vec<u64>)> = cur
                .par_chunks(8192)
                .map(|part| {
                    let mut masks = Vec::with_capacity(part.len());
                    let mut next = Vec::new();
                    for &node in part {
                        let t = unravel(node, g);
                        let slots = layout.child_slots(l, t);
                        let mut m = 0u16;
                        for c in 0..16u8 {
                            if slots & (1 << c) != 0 {
                                let ci = ravel(layout.child(l, t, c), pg);
                                if kb[ci as usize] {
                                    m |= 1 << c;
                                    next.push(ci);
                                }
                            }
                        }
                        masks.push(m);
                    }
                    (masks, next)
                })
                .collect();
            let mut masks = Vec::with_capacity(cur.len());
            let mut next = Vec::new();
            for (m, n) in parts {
                masks.extend(m);
                next.extend(n);
            }
            (masks, next)
        } else {
            (vec![0; cur.len()], Vec::new())
        };
        out.kept_nodes += cur.len() as u64;
        out.levels.push(LevelNodes {
            level: l,
            nodes: std::mem::take(&mut cur),
            masks,
        });
        if l <= 1 || next.is_empty() {
            break;
        }
        cur = next;
        l -= 1;
    }
    out
}

/// True when a coefficient of node `t` of level `l` is nonzero in any plane.
fn node_nonzero(layout: &Layout, planes: &[&[i32]], l: usize, t: [usize; 4]) -> bool {
    let hx = layout.high_mask(l, t);
    (1..16u8).filter(|&s| s & !hx == 0).any(|s| {
        let i = layout.coef_index(l, t, s);
        planes.iter().any(|p| p[i] != 0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_of_odd_and_flat_dims() {
        let lay = Layout::new([3, 5, 1, 8]);
        // 3 -> 2 -> 1; 5 -> 3 -> 2 -> 1; 8 -> 4 -> 2 -> 1
        assert_eq!(lay.levels(), 3);
        assert_eq!(lay.grid(1), [2, 3, 1, 4]);
        assert_eq!(lay.grid(3), [1, 1, 1, 1]);
        assert_eq!(lay.split_mask(1), 0b1101);
        assert_eq!(lay.split_mask(3), 0b0101);
        // Node t=(1,2,0,3) at level 1: axis 0 high length 3-2=1 -> t0=1 has none;
        // axis 1 high length 5-3=2 -> t1=2 has none; axis 3: 8-4=4 -> t3=3 has one.
        assert_eq!(lay.high_mask(1, [1, 2, 0, 3]), 0b0001);
        assert_eq!(lay.high_mask(1, [0, 1, 0, 0]), 0b1101);
        // Level 2 grid (1,2,1,2) from level-1 grid (2,3,1,4): node t=(0,1,0,1)
        // has children x1 in {0,1}, x2 in {2} (3 does not exist), d2 in {2,3}.
        let slots = lay.child_slots(2, [0, 1, 0, 1]);
        let expect: u16 = (1 << 0b0000) | (1 << 0b0001) | (1 << 0b1000) | (1 << 0b1001);
        assert_eq!(slots, expect);
        assert_eq!(Layout::new([1, 1, 1, 1]).levels(), 0);
        assert_eq!(Layout::new([1, 1, 1, 1]).full_nodes(), 1);
    }

    #[test]
    fn every_coefficient_belongs_to_exactly_one_node() {
        for dims in [[3, 5, 7, 11], [1, 6, 1, 9], [4, 4, 2, 2], [1, 1, 1, 2]] {
            let lay = Layout::new(dims);
            let n: usize = dims.iter().product();
            let mut hits = vec![0u32; n];
            hits[0] += 1; // DC of the root
            for l in 1..=lay.levels() {
                let g = lay.grid(l);
                for i in 0..lay.grid_nodes(l) {
                    let t = unravel(i, g);
                    let hx = lay.high_mask(l, t);
                    for s in 1..16u8 {
                        if s & !hx == 0 {
                            hits[lay.coef_index(l, t, s)] += 1;
                        }
                    }
                }
            }
            assert!(hits.iter().all(|&h| h == 1), "{dims:?}");
        }
    }

    /// C-order index in an 8^4 field.
    fn at8(p: [usize; 4]) -> usize {
        ((p[0] * 8 + p[1]) * 8 + p[2]) * 8 + p[3]
    }

    #[test]
    fn pruning_removes_exactly_the_all_zero_leaves() {
        let lay = Layout::new([8, 8, 8, 8]);
        assert_eq!(lay.full_nodes(), 256 + 16 + 1);
        let mut plane = vec![0i32; 8 * 8 * 8 * 8];
        // All zero: only the (always kept) root remains.
        let p = build(&lay, &[&plane]);
        assert_eq!((p.full_nodes, p.kept_nodes), (273, 1));
        assert_eq!(p.levels.len(), 1);
        // One detail of level-1 node (3,0,1,2), subband "x1 high": it sits at
        // (3 + 4, 0, 1, 2). Its chain: level-2 node (1,0,0,1), the root.
        plane[at8([7, 0, 1, 2])] = 5;
        // One detail of level-2 node (0,1,1,1), subband "d2 high": (0,1,1,1+2).
        plane[at8([0, 1, 1, 3])] = -1;
        // A second plane with a detail in the same level-1 node keeps nothing new.
        let mut other = vec![0i32; plane.len()];
        other[at8([3, 4, 1, 2])] = 2;
        let p = build(&lay, &[&plane, &other]);
        assert_eq!(p.kept_nodes, 4, "root + 2 level-2 nodes + 1 leaf");
        let lv: Vec<usize> = p.levels.iter().map(|l| l.level).collect();
        assert_eq!(lv, [3, 2, 1]);
        // Root children in slot order: (0,1,1,1) is slot 0b0111, (1,0,0,1) slot 0b1001.
        assert_eq!(p.levels[0].masks, [(1 << 7) | (1 << 9)]);
        assert_eq!(
            p.levels[1].nodes,
            [ravel([0, 1, 1, 1], [2; 4]), ravel([1, 0, 0, 1], [2; 4])]
        );
        // (3,0,1,2) = 2*(1,0,0,1) + (1,0,1,0): slot 0b1010 of the second level-2 node.
        assert_eq!(p.levels[1].masks, [0, 1 << 10]);
        assert_eq!(p.levels[2].nodes, [ravel([3, 0, 1, 2], [4; 4])]);
    }
}
