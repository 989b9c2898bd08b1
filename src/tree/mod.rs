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
        let mut m = 0;
        for k in 0..4 {
            if t[k] < p[k] - g[k] {
                m |= axis_bit(k);
            }
        }
        m
    }

    /// Mask of the child slots of node `t` of level `l` that exist on the
    /// level-`l-1` grid (bit `c` for slot `c`). 0 at level 1 and below.
    #[inline]
    pub fn child_slots(&self, l: usize, t: [usize; 4]) -> u16 {
        if l <= 1 {
            return 0;
        }
        // Axes on which the odd child exists; the even child always does.
        let p = self.grids[l - 1];
        let split = self.split_mask(l);
        let mut odd = 0u8;
        for k in 0..4 {
            if split & axis_bit(k) != 0 && 2 * t[k] + 1 < p[k] {
                odd |= axis_bit(k);
            }
        }
        subbands(odd)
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

    /// Offset (in the C-order plane) of subband `s` from subband 0 of a
    /// node of level `l`: the low-grid length on every axis of `s`.
    #[inline]
    pub fn subband_offset(&self, l: usize, s: u8) -> usize {
        let g = self.grids[l];
        let d = self.dims;
        let mut p = [0usize; 4];
        for k in 0..4 {
            if s & axis_bit(k) != 0 {
                p[k] = g[k];
            }
        }
        ((p[0] * d[1] + p[1]) * d[2] + p[2]) * d[3] + p[3]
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
    SUBSETS[(hx & 15) as usize]
}

/// `SUBSETS[m]` has bit `s` set for every `s` with `s & !m == 0`.
const SUBSETS: [u16; 16] = {
    let mut t = [0u16; 16];
    let mut m = 0;
    while m < 16 {
        let mut s = 0;
        while s < 16 {
            if s & !m == 0 {
                t[m] |= 1 << s;
            }
            s += 1;
        }
        m += 1;
    }
    t
};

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

/// Where [`build`] reads the (quantised) coefficients: `C` planes in the
/// Mallat layout, each value read exactly once.
pub trait Source: Sync {
    /// Number of planes (channels).
    fn channels(&self) -> usize;
    /// Coded value of plane `ch` at linear index `i`.
    fn value(&self, ch: usize, i: usize) -> i32;
}

/// Integer planes used as they are.
impl Source for [&[i32]] {
    fn channels(&self) -> usize {
        self.len()
    }
    #[inline]
    fn value(&self, ch: usize, i: usize) -> i32 {
        self[ch][i]
    }
}

/// The kept nodes of one level, in stream order, with their records.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LevelNodes {
    /// The level (`L` for the root, 1 for the leaves).
    pub level: usize,
    /// Linear index ([`ravel`]) of each node on the level grid, in stream order.
    pub nodes: Vec<u64>,
    /// Child mask of each node (bit `c` set when child slot `c` is kept).
    pub masks: Vec<u16>,
    /// Significance mask of each node and channel (`nodes.len() * C`).
    pub sig: Vec<u16>,
    /// Nonzero values, node by node, channel by channel, subband by subband.
    pub vals: Vec<i32>,
    /// `vals[val_start[i]..val_start[i + 1]]` are node `i`'s values.
    pub val_start: Vec<u64>,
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

/// Grid nodes per parallel block of [`build`].
const BLOCK: usize = 4096;

/// The records of a run of [`BLOCK`] grid nodes, in grid (C) order.
#[derive(Default)]
struct Block {
    sig: Vec<u16>,
    /// `BLOCK + 1` offsets into `vals`.
    off: Vec<u32>,
    vals: Vec<i32>,
    keep: Vec<bool>,
}

/// Builds the tree of the coefficient planes (each in the Mallat layout of
/// `layout`), prunes it bottom-up and orders it breadth-first (lfw §5.3).
///
/// A node is kept when one of its coefficients is nonzero or one of its
/// children is kept (so all-zero leaves go, repeatedly, paper 4.1.1); the
/// root is always kept. Within a level, nodes follow their parents' order,
/// and the children of one parent follow their slot number: a Z-order
/// (Morton order, axis `x1` most significant) over the level grid.
///
/// The coefficients are read once per level in grid order (sequential in
/// every subband), and the records of kept nodes are then copied into
/// stream order.
pub fn build<S: Source + ?Sized>(layout: &Layout, src: &S) -> Pruned {
    let levels = layout.levels();
    let c = src.channels();
    // Records and keep flags per level, from the leaves up (index 0 unused
    // except for L = 0, where the root is level 0).
    let mut recs: Vec<Vec<Block>> = (0..=levels).map(|_| Vec::new()).collect();
    for l in (1..=levels).chain(if levels == 0 { Some(0) } else { None }) {
        let g = layout.grid(l);
        let n = layout.grid_nodes(l) as usize;
        let root = l == levels;
        let below: Option<&Vec<Block>> = if l > 1 { Some(&recs[l - 1]) } else { None };
        // Subband offsets from subband 0, and the subbands a node holds
        // (all of the level's, or a subset on the odd edges).
        let offs: [usize; 16] = std::array::from_fn(|s| layout.subband_offset(l, s as u8));
        let first = if root { 0 } else { 1 };
        let partial: Vec<Vec<u8>> = (0..16u8)
            .map(|hx| (first..16u8).filter(|&s| s & !hx == 0).collect())
            .collect();
        let full = partial[layout.split_mask(l) as usize].clone();
        let blocks: Vec<Block> = (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|bi| {
                let lo = bi * BLOCK;
                let hi = (lo + BLOCK).min(n);
                let mut b = Block {
                    sig: Vec::with_capacity((hi - lo) * c),
                    off: Vec::with_capacity(hi - lo + 1),
                    vals: Vec::new(),
                    keep: Vec::with_capacity(hi - lo),
                };
                b.off.push(0);
                let split = layout.split_mask(l);
                let mut t = unravel(lo as u64, g);
                for _ in lo..hi {
                    let hx = layout.high_mask(l, t);
                    let list: &[u8] = if hx == split {
                        &full
                    } else {
                        &partial[hx as usize]
                    };
                    let base = layout.coef_index(l, t, 0);
                    let mut any = false;
                    for ch in 0..c {
                        let mut sig = 0u16;
                        for &s in list {
                            let v = src.value(ch, base + offs[s as usize]);
                            if v != 0 {
                                sig |= 1 << s;
                                b.vals.push(v);
                            }
                        }
                        any |= sig != 0;
                        b.sig.push(sig);
                    }
                    b.off.push(b.vals.len() as u32);
                    let keep = root
                        || any
                        || below.is_some_and(|bl| {
                            let slots = layout.child_slots(l, t);
                            let pg = layout.grid(l - 1);
                            (0..16u8)
                                .filter(|&cs| cs & !split == 0 && slots & (1 << cs) != 0)
                                .any(|cs| {
                                    let ci = ravel(layout.child(l, t, cs), pg) as usize;
                                    bl[ci / BLOCK].keep[ci % BLOCK]
                                })
                        });
                    b.keep.push(keep);
                    // Next grid position in C order.
                    for k in (0..4).rev() {
                        t[k] += 1;
                        if t[k] < g[k] {
                            break;
                        }
                        t[k] = 0;
                    }
                }
                b
            })
            .collect();
        recs[l] = blocks;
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
        let here = &recs[l];
        let kb = if l >= 2 { Some(&recs[l - 1]) } else { None };
        let parts: Vec<LevelNodes> = cur
            .par_chunks(8192)
            .map(|part| {
                let mut o = LevelNodes {
                    level: l,
                    nodes: Vec::new(),
                    masks: Vec::with_capacity(part.len()),
                    sig: Vec::with_capacity(part.len() * c),
                    vals: Vec::new(),
                    val_start: Vec::with_capacity(part.len()),
                };
                for &node in part {
                    let gi = node as usize;
                    let b = &here[gi / BLOCK];
                    let j = gi % BLOCK;
                    o.sig.extend_from_slice(&b.sig[j * c..(j + 1) * c]);
                    o.val_start.push(o.vals.len() as u64);
                    o.vals
                        .extend_from_slice(&b.vals[b.off[j] as usize..b.off[j + 1] as usize]);
                    let mut m = 0u16;
                    if let Some(kb) = kb {
                        let t = unravel(node, g);
                        let slots = layout.child_slots(l, t);
                        let pg = layout.grid(l - 1);
                        for cs in 0..16u8 {
                            if slots & (1 << cs) != 0 {
                                let ci = ravel(layout.child(l, t, cs), pg);
                                if kb[ci as usize / BLOCK].keep[ci as usize % BLOCK] {
                                    m |= 1 << cs;
                                    o.nodes.push(ci);
                                }
                            }
                        }
                    }
                    o.masks.push(m);
                }
                o
            })
            .collect();
        let mut lv = LevelNodes {
            level: l,
            nodes: std::mem::take(&mut cur),
            ..LevelNodes::default()
        };
        let mut next = Vec::new();
        for p in parts {
            let base = lv.vals.len() as u64;
            lv.masks.extend(p.masks);
            lv.sig.extend(p.sig);
            lv.val_start.extend(p.val_start.iter().map(|v| v + base));
            lv.vals.extend(p.vals);
            next.extend(p.nodes);
        }
        lv.val_start.push(lv.vals.len() as u64);
        out.kept_nodes += lv.nodes.len() as u64;
        out.levels.push(lv);
        // This level's records are no longer needed.
        recs[l] = Vec::new();
        if l <= 1 || next.is_empty() {
            break;
        }
        cur = next;
        l -= 1;
    }
    out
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
        let p = build(&lay, &[&plane[..]][..]);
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
        let p = build(&lay, &[&plane[..], &other[..]][..]);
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
