//! The trees evaluator on hand-built forests whose outputs are known in closed form: the
//! split rule (x <= threshold goes left, NaN to its missing side), per-column sums with the
//! baseline, groups of more than sixteen trees of mixed depths, and every damage refused.

use tatic_core::forest::{Forest, ForestArrays};

/// Owned arrays of a forest, built tree by tree.
#[derive(Default, Clone)]
struct Build {
    feature: Vec<i64>,
    threshold: Vec<f64>,
    left: Vec<i64>,
    right: Vec<i64>,
    value: Vec<f64>,
    missing_left: Vec<bool>,
    is_leaf: Vec<bool>,
    offset: Vec<i64>,
    output: Vec<i64>,
    baseline: Vec<f64>,
}

impl Build {
    fn new(baseline: &[f64]) -> Self {
        Self { offset: vec![0], baseline: baseline.to_vec(), ..Default::default() }
    }

    fn split(&mut self, f: i64, thr: f64, l: i64, r: i64, missing_left: bool) {
        self.feature.push(f);
        self.threshold.push(thr);
        self.left.push(l);
        self.right.push(r);
        self.value.push(0.0);
        self.missing_left.push(missing_left);
        self.is_leaf.push(false);
    }

    fn leaf(&mut self, v: f64) {
        self.feature.push(0);
        self.threshold.push(0.0);
        self.left.push(0);
        self.right.push(0);
        self.value.push(v);
        self.missing_left.push(false);
        self.is_leaf.push(true);
    }

    fn end_tree(&mut self, col: i64) {
        self.offset.push(self.feature.len() as i64);
        self.output.push(col);
    }

    /// A stump on feature f: leaf `lo` when x <= thr, `hi` above, NaN to `hi` unless
    /// `missing_left`.
    fn stump(&mut self, col: i64, f: i64, thr: f64, lo: f64, hi: f64, missing_left: bool) {
        self.split(f, thr, 1, 2, missing_left);
        self.leaf(lo);
        self.leaf(hi);
        self.end_tree(col);
    }

    fn arrays(&self) -> ForestArrays<'_> {
        ForestArrays {
            feature: &self.feature,
            threshold: &self.threshold,
            left: &self.left,
            right: &self.right,
            value: &self.value,
            missing_left: &self.missing_left,
            is_leaf: &self.is_leaf,
            offset: &self.offset,
            output: &self.output,
            baseline: &self.baseline,
        }
    }

    fn forest(&self, n_features: usize) -> Forest {
        match Forest::new(&self.arrays(), n_features) {
            Ok(f) => f,
            Err(e) => panic!("a valid forest was refused: {e}"),
        }
    }
}

fn raw(f: &Forest, x: &[f64]) -> Vec<f64> {
    let mut out = vec![f64::NAN; f.n_out()];
    if let Err(e) = f.raw_into(x, &mut out) {
        panic!("raw_into failed: {e}");
    }
    out
}

#[test]
fn a_stump_sends_equal_values_left_and_nan_to_its_missing_side() {
    let mut b = Build::new(&[10.0]);
    b.stump(0, 1, 0.5, -1.0, 2.0, false);
    let f = b.forest(2);
    assert_eq!(raw(&f, &[9.0, 0.5]), vec![9.0]); // x == threshold goes left
    assert_eq!(raw(&f, &[9.0, 0.500001]), vec![12.0]);
    assert_eq!(raw(&f, &[9.0, f64::NAN]), vec![12.0]);
    let mut b2 = Build::new(&[10.0]);
    b2.stump(0, 1, 0.5, -1.0, 2.0, true);
    assert_eq!(raw(&b2.forest(2), &[9.0, f64::NAN]), vec![9.0]);
}

#[test]
fn a_deep_tree_reaches_the_leaf_its_path_names() {
    // A chain: x0 <= k goes left to a leaf worth k, else right to the next split, 30 deep.
    let depth = 30;
    let mut b = Build::new(&[0.0]);
    for k in 0..depth {
        let here = 2 * k as i64;
        b.split(0, k as f64, here + 1, here + 2, true);
        b.leaf(k as f64);
    }
    b.leaf(100.0);
    b.end_tree(0);
    let f = b.forest(1);
    assert_eq!(f.depth(), depth);
    for (x, want) in [(-3.0, 0.0), (0.0, 0.0), (0.5, 1.0), (17.0, 17.0), (29.5, 100.0)] {
        assert_eq!(raw(&f, &[x]), vec![want], "x = {x}");
    }
    assert_eq!(raw(&f, &[f64::NAN]), vec![0.0]);
}

#[test]
fn many_trees_of_mixed_depth_sum_per_column_in_tree_order() {
    // 37 trees (three groups), alternating columns, stumps and two-level trees.
    let mut b = Build::new(&[0.25, -1.0, 3.0]);
    let mut expect = [0.25, -1.0, 3.0];
    let x = [0.3, -2.0, 7.0];
    let mut sums = [0.0f64; 3];
    for t in 0..37i64 {
        let col = t % 3;
        let lo = 0.1 * t as f64;
        let hi = -0.01 * (t * t) as f64;
        if t % 4 == 0 {
            // x2 <= 5 ? (x0 <= 0.2 ? lo : hi) : 1000
            b.split(2, 5.0, 1, 4, true);
            b.split(0, 0.2, 2, 3, true);
            b.leaf(lo);
            b.leaf(hi);
            b.leaf(1000.0);
            b.end_tree(col);
            sums[col as usize] += 1000.0;
        } else {
            b.stump(col, 1, -2.0 + 0.001 * t as f64, lo, hi, true);
            sums[col as usize] += lo; // x1 = -2 <= every threshold here
        }
    }
    for c in 0..3 {
        expect[c] += sums[c];
    }
    let f = b.forest(3);
    assert_eq!(f.n_trees(), 37);
    assert_eq!(raw(&f, &x), expect.to_vec());
}

#[test]
fn damaged_forests_are_refused_with_an_error() {
    let mut good = Build::new(&[0.0, 0.0]);
    good.stump(0, 0, 0.0, 1.0, 2.0, true);
    good.stump(1, 1, 0.0, 1.0, 2.0, true);
    assert!(Forest::new(&good.arrays(), 2).is_ok());
    let cases: Vec<(&str, Box<dyn Fn(&mut Build)>)> = vec![
        ("child before its parent", Box::new(|b| b.left[0] = 0)),
        ("child past its tree", Box::new(|b| b.right[0] = 3)),
        ("feature past the row", Box::new(|b| b.feature[3] = 2)),
        ("negative feature", Box::new(|b| b.feature[0] = -1)),
        ("NaN threshold", Box::new(|b| b.threshold[0] = f64::NAN)),
        ("infinite leaf", Box::new(|b| b.value[1] = f64::INFINITY)),
        ("output column past the baseline", Box::new(|b| b.output[1] = 2)),
        ("offsets not a partition", Box::new(|b| b.offset[1] = 7)),
        ("empty tree", Box::new(|b| b.offset[1] = 0)),
        ("arrays of different lengths", Box::new(|b| b.value.push(0.0))),
        ("non-finite baseline", Box::new(|b| b.baseline[0] = f64::NAN)),
    ];
    for (what, damage) in cases {
        let mut b = good.clone();
        damage(&mut b);
        assert!(Forest::new(&b.arrays(), 2).is_err(), "accepted: {what}");
    }
    assert!(Forest::new(&good.arrays(), 0).is_err(), "accepted: no features");
    let f = good.forest(2);
    let mut out = [0.0; 2];
    assert!(f.raw_into(&[0.0], &mut out).is_err(), "accepted a short row");
    assert!(f.raw_into(&[0.0, 0.0], &mut out[..1]).is_err(), "accepted a short output");
}
