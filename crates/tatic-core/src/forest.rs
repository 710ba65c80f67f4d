//! Gradient-boosted regression trees evaluated one row at a time: the trees intent engine's
//! streaming step (`python/tatic/intent/trees.py`, card kind "trees").
//!
//! The reference is the numpy `Forest` of that module, which reads scikit-learn's exported
//! node arrays. A split sends x to the left when `x <= threshold` and a NaN to the side its
//! `missing_left` flag names (scikit-learn's rule for numerical splits); every tree adds its
//! leaf to one raw output column, in tree order, and the column's baseline is added last. The
//! sums run in that order in float64, as numpy's `bincount` does, so the outputs are the
//! reference's bits, not merely close to them.
//!
//! Nodes are packed into one array of 16-byte records (threshold or leaf value, feature,
//! child offsets, flags), four to a cache line, where the reference reads six arrays; a leaf's
//! children are itself, so a walk needs no leaf test. The trees are walked sixteen at a time,
//! level by level: their loads are independent, so the core overlaps the cache misses (the
//! shipped forest's 3.5 MB do not fit a core's L2). Construction validates everything a
//! damaged file could break (children are later nodes of the same tree, so every path ends;
//! features and output columns in range); `raw_into` then cannot index out of bounds or
//! loop, and allocates nothing.

use crate::error::{Error, Result};

const MISSING_RIGHT: u8 = 1;
/// Trees walked together, level by level.
const GROUP: usize = 16;

/// 16 bytes: four nodes per cache line.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Node {
    /// The split threshold, or the leaf's value.
    value: f64,
    feature: u16,
    /// Children as offsets from this node; a leaf's are 0, so a walk that reaches a leaf
    /// stays there without a test.
    left: u16,
    right: u16,
    flags: u8,
}

/// The most nodes a tree and the most features a row may have (children and features are
/// stored in 16 bits; scikit-learn's trees have at most 2 x `max_leaf_nodes` - 1 nodes).
pub const MAX_TREE_NODES: usize = 1 << 16;
pub const MAX_FEATURES: usize = 1 << 16;

/// The exported arrays of a forest, borrowed as the safetensors file holds them (children
/// indexed within their tree, as scikit-learn numbers them).
#[derive(Clone, Copy, Debug)]
pub struct ForestArrays<'a> {
    pub feature: &'a [i64],
    pub threshold: &'a [f64],
    pub left: &'a [i64],
    pub right: &'a [i64],
    pub value: &'a [f64],
    pub missing_left: &'a [bool],
    pub is_leaf: &'a [bool],
    /// Tree t holds nodes `offset[t]..offset[t + 1]`.
    pub offset: &'a [i64],
    /// The raw output column tree t adds to.
    pub output: &'a [i64],
    /// One per raw output column.
    pub baseline: &'a [f64],
}

/// An immutable forest: shared by every stream of a model.
#[derive(Clone, Debug)]
pub struct Forest {
    nodes: Vec<Node>,
    roots: Vec<u32>,
    output: Vec<u32>,
    baseline: Vec<f64>,
    n_features: usize,
    depth: usize,
    group_depth: Vec<u32>,
}

fn bad(msg: impl Into<String>) -> Error {
    Error::Weights(format!("trees: {}", msg.into()))
}

impl Forest {
    /// Validates and packs the arrays; `n_features` is the input row's length.
    pub fn new(a: &ForestArrays<'_>, n_features: usize) -> Result<Self> {
        let n = a.feature.len();
        let lens = [
            a.threshold.len(),
            a.left.len(),
            a.right.len(),
            a.value.len(),
            a.missing_left.len(),
            a.is_leaf.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(bad("node arrays differ in length"));
        }
        if n_features == 0 {
            return Err(bad("a forest reads at least one feature"));
        }
        if n > u32::MAX as usize || n_features > MAX_FEATURES {
            return Err(bad(format!("at most {MAX_FEATURES} features and 2^32 nodes")));
        }
        let off = a.offset;
        if off.is_empty()
            || off[0] != 0
            || off[off.len() - 1] != n as i64
            || off.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(bad("trees.offset is not a partition of the nodes"));
        }
        let n_trees = off.len() - 1;
        let n_out = a.baseline.len();
        if a.output.len() != n_trees {
            return Err(bad(format!("trees.output holds {} columns for {n_trees} trees", a.output.len())));
        }
        if a.baseline.iter().any(|b| !b.is_finite()) {
            return Err(bad("baseline is not finite"));
        }
        let mut output = Vec::with_capacity(n_trees);
        for &c in a.output {
            if c < 0 || c as usize >= n_out {
                return Err(bad(format!("trees.output names column {c} of {n_out}")));
            }
            output.push(c as u32);
        }
        let mut nodes = Vec::with_capacity(n);
        let mut roots = Vec::with_capacity(n_trees);
        for t in 0..n_trees {
            let (start, end) = (off[t] as usize, off[t + 1] as usize);
            roots.push(start as u32);
            if end - start > MAX_TREE_NODES {
                return Err(bad(format!("tree {t} has {} nodes, more than {MAX_TREE_NODES}", end - start)));
            }
            let size = (end - start) as i64;
            for i in start..end {
                let local = (i - start) as i64;
                if a.is_leaf[i] {
                    if !a.value[i].is_finite() {
                        return Err(bad("a leaf value is not finite"));
                    }
                    nodes.push(Node { value: a.value[i], feature: 0, left: 0, right: 0, flags: 0 });
                    continue;
                }
                let (l, r, f) = (a.left[i], a.right[i], a.feature[i]);
                // Children after their parent within its tree (scikit-learn fills nodes depth
                // first): every path strictly advances, so it ends within the tree.
                if l <= local || r <= local || l >= size || r >= size {
                    return Err(bad("a split's children are not later nodes of its tree"));
                }
                if f < 0 || f as usize >= n_features || a.threshold[i].is_nan() {
                    return Err(bad(format!(
                        "a split reads a feature outside 0..{} or has no \
                        threshold",
                        n_features.saturating_sub(1)
                    )));
                }
                nodes.push(Node {
                    value: a.threshold[i],
                    feature: f as u16,
                    left: (l - local) as u16,
                    right: (r - local) as u16,
                    flags: if a.missing_left[i] { 0 } else { MISSING_RIGHT },
                });
            }
        }
        let mut forest = Self {
            nodes,
            roots,
            output,
            baseline: a.baseline.to_vec(),
            n_features,
            depth: 0,
            group_depth: Vec::new(),
        };
        (forest.group_depth, forest.depth) = forest.depths();
        Ok(forest)
    }

    /// Splits on the longest path of every group of `GROUP` trees, and of them all.
    fn depths(&self) -> (Vec<u32>, usize) {
        let mut depth = vec![0u32; self.nodes.len()];
        // Children come after their parents, so one forward pass sees every parent first.
        for i in 0..self.nodes.len() {
            let nd = self.nodes[i];
            if nd.left != 0 {
                depth[i + nd.left as usize] = depth[i] + 1;
                depth[i + nd.right as usize] = depth[i] + 1;
            }
        }
        let mut ends: Vec<usize> = self.roots.iter().skip(1).map(|&r| r as usize).collect();
        ends.push(self.nodes.len());
        let tree_depth: Vec<u32> = self
            .roots
            .iter()
            .zip(&ends)
            .map(|(&r, &e)| depth[r as usize..e].iter().copied().max().unwrap_or(0))
            .collect();
        let groups = tree_depth.chunks(GROUP).map(|g| g.iter().copied().max().unwrap_or(0));
        (groups.collect(), tree_depth.iter().copied().max().unwrap_or(0) as usize)
    }

    pub fn n_trees(&self) -> usize {
        self.roots.len()
    }

    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }

    pub fn n_features(&self) -> usize {
        self.n_features
    }

    pub fn n_out(&self) -> usize {
        self.baseline.len()
    }

    /// Splits on the longest path from a root to a leaf.
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// Raw scores of one row: `out[c]` = baseline[c] + the leaves of the trees of column c.
    pub fn raw_into(&self, x: &[f64], out: &mut [f64]) -> Result<()> {
        if x.len() != self.n_features {
            return Err(Error::Shape { what: "trees input".into(), expected: self.n_features, got: x.len() });
        }
        if out.len() != self.baseline.len() {
            return Err(Error::Shape {
                what: "trees output".into(),
                expected: self.baseline.len(),
                got: out.len(),
            });
        }
        out.fill(0.0);
        let mut idx = [0u32; GROUP];
        for ((roots, cols), &depth) in
            self.roots.chunks(GROUP).zip(self.output.chunks(GROUP)).zip(&self.group_depth)
        {
            let n = roots.len();
            idx[..n].copy_from_slice(roots);
            // Level by level over the group's trees: their loads are independent, so the
            // core overlaps the cache misses that one path at a time would wait for in turn.
            // A level that moves no tree means every one stands on its leaf: most paths are
            // far shorter than the group's deepest.
            for _ in 0..depth {
                let mut moved = 0u32;
                for i in idx[..n].iter_mut() {
                    let nd = &self.nodes[*i as usize];
                    let v = x[nd.feature as usize];
                    let go_right = if v.is_nan() { nd.flags & MISSING_RIGHT != 0 } else { v > nd.value };
                    let step = u32::from(if go_right { nd.right } else { nd.left });
                    *i += step;
                    moved |= step;
                }
                if moved == 0 {
                    break;
                }
            }
            // In tree order, as the reference sums.
            for (i, &c) in idx[..n].iter().zip(cols) {
                out[c as usize] += self.nodes[*i as usize].value;
            }
        }
        for (o, b) in out.iter_mut().zip(&self.baseline) {
            *o += *b;
        }
        Ok(())
    }
}

/// The running summary a trees engine reads (`tatic.intent.trees.RunningSummary`): per
/// feature the mean, population std, min, max and last value of the steps so far, then the
/// step count. The same float64 operations in the same order as the numpy reference
/// (Welford's update; NaN propagates through min and max as numpy's do), so the same bits.
#[derive(Clone, Debug)]
pub struct RunningSummary {
    d: usize,
    n: u64,
    mean: Vec<f64>,
    m2: Vec<f64>,
    row: Vec<f64>,
}

/// numpy's minimum / maximum: NaN if either is NaN.
fn np_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if b < a {
        b
    } else {
        a
    }
}

fn np_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if b > a {
        b
    } else {
        a
    }
}

impl RunningSummary {
    pub const STATS: usize = 5;

    pub fn new(d: usize) -> Self {
        let mut s =
            Self { d, n: 0, mean: vec![0.0; d], m2: vec![0.0; d], row: vec![0.0; Self::STATS * d + 1] };
        s.reset();
        s
    }

    pub fn reset(&mut self) {
        let d = self.d;
        self.n = 0;
        self.mean.fill(0.0);
        self.m2.fill(0.0);
        self.row.fill(0.0);
        self.row[2 * d..3 * d].fill(f64::INFINITY);
        self.row[3 * d..4 * d].fill(f64::NEG_INFINITY);
    }

    pub fn steps(&self) -> u64 {
        self.n
    }

    /// One step of x (d,); then `row()` is the summary of the steps so far.
    pub fn update(&mut self, x: &[f64]) -> Result<()> {
        let d = self.d;
        if x.len() != d {
            return Err(Error::Shape { what: "trees features".into(), expected: d, got: x.len() });
        }
        self.n += 1;
        let n = self.n as f64;
        let (stats, rest) = self.row.split_at_mut(4 * d);
        let (means, stats) = stats.split_at_mut(d);
        let (stds, stats) = stats.split_at_mut(d);
        let (lo, hi) = stats.split_at_mut(d);
        let last = &mut rest[..d];
        for j in 0..d {
            let delta = x[j] - self.mean[j];
            self.mean[j] += delta / n;
            self.m2[j] += delta * (x[j] - self.mean[j]);
            lo[j] = np_min(lo[j], x[j]);
            hi[j] = np_max(hi[j], x[j]);
            last[j] = x[j];
            means[j] = self.mean[j];
            stds[j] = (np_max(self.m2[j], 0.0) / n).sqrt();
        }
        self.row[Self::STATS * d] = n;
        Ok(())
    }

    /// [mean, std, min, max, last] per feature, then the count: (5 d + 1,).
    pub fn row(&self) -> &[f64] {
        &self.row
    }
}

/// A trees engine's streaming state: the running summary and the forest that reads it.
#[derive(Clone, Debug)]
pub struct TreesStream {
    forest: std::sync::Arc<Forest>,
    summary: RunningSummary,
}

impl TreesStream {
    /// `d` features per step; the forest must read their summary (5 d + 1 values).
    pub fn new(forest: std::sync::Arc<Forest>, d: usize) -> Result<Self> {
        if forest.n_features() != RunningSummary::STATS * d + 1 {
            return Err(bad(format!(
                "the forest reads {} values, the summary of {d} features has {}",
                forest.n_features(),
                RunningSummary::STATS * d + 1
            )));
        }
        Ok(Self { forest, summary: RunningSummary::new(d) })
    }

    pub fn reset(&mut self) {
        self.summary.reset();
    }

    pub fn steps(&self) -> u64 {
        self.summary.steps()
    }

    pub fn dim(&self) -> usize {
        self.summary.d
    }

    pub fn forest(&self) -> &Forest {
        &self.forest
    }

    /// One semantic step: the summary takes x (d,), the forest's raw scores go to `out`.
    pub fn step(&mut self, x: &[f64], out: &mut [f64]) -> Result<()> {
        self.summary.update(x)?;
        self.forest.raw_into(self.summary.row(), out)
    }
}
