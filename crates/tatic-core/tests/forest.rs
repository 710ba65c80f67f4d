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

type Damage = Box<dyn Fn(&mut Build)>;

#[test]
fn damaged_forests_are_refused_with_an_error() {
    let mut good = Build::new(&[0.0, 0.0]);
    good.stump(0, 0, 0.0, 1.0, 2.0, true);
    good.stump(1, 1, 0.0, 1.0, 2.0, true);
    assert!(Forest::new(&good.arrays(), 2).is_ok());
    let cases: Vec<(&str, Damage)> = vec![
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

#[test]
fn the_running_summary_is_the_closed_form_of_the_steps_so_far() {
    use tatic_core::forest::RunningSummary;

    let xs = [[1.0, -2.0], [3.0, 4.0], [2.0, 0.5], [6.0, -1.0]];
    let mut s = RunningSummary::new(2);
    for (k, x) in xs.iter().enumerate() {
        s.update(x).unwrap_or_else(|e| panic!("{e}"));
        let n = (k + 1) as f64;
        let row = s.row();
        for j in 0..2 {
            let col: Vec<f64> = xs[..=k].iter().map(|r| r[j]).collect();
            let mean = col.iter().sum::<f64>() / n;
            let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
            let lo = col.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = col.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert!((row[j] - mean).abs() < 1e-12);
            assert!((row[2 + j] - var.sqrt()).abs() < 1e-12);
            assert_eq!((row[4 + j], row[6 + j], row[8 + j]), (lo, hi, x[j]));
        }
        assert_eq!(row[10], n);
    }
    // NaN reaches min and max as numpy's minimum / maximum carry it; reset forgets it.
    s.update(&[f64::NAN, 0.0]).unwrap_or_else(|e| panic!("{e}"));
    assert!(s.row()[4].is_nan() && s.row()[6].is_nan() && s.row()[0].is_nan());
    assert!(s.update(&[0.0]).is_err());
    s.reset();
    s.update(&[5.0, 7.0]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.row(), &[5.0, 7.0, 0.0, 0.0, 5.0, 7.0, 5.0, 7.0, 5.0, 7.0, 1.0]);
}

#[test]
fn a_trees_stream_is_the_forest_on_the_summary_so_far() {
    use std::sync::Arc;
    use tatic_core::forest::{RunningSummary, TreesStream};

    // One feature: the forest reads [mean, std, min, max, last, n]; a stump on the max.
    let mut b = Build::new(&[0.0]);
    b.stump(0, 3, 2.5, -1.0, 1.0, true);
    b.stump(0, 5, 1.5, 10.0, 20.0, true); // on the count
    let f = Arc::new(b.forest(6));
    assert!(TreesStream::new(Arc::clone(&f), 2).is_err()); // 11 summary values, not 6
    let mut s = TreesStream::new(Arc::clone(&f), 1).unwrap_or_else(|e| panic!("{e}"));
    let mut out = [0.0];
    let mut reference = RunningSummary::new(1);
    for (x, want) in [(1.0, 9.0), (2.0, 19.0), (3.0, 21.0), (0.0, 21.0)] {
        s.step(&[x], &mut out).unwrap_or_else(|e| panic!("{e}"));
        reference.update(&[x]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out[0], want, "x = {x}");
        assert_eq!(out[0], raw(&f, reference.row())[0]);
    }
    assert_eq!(s.steps(), 4);
    s.reset();
    s.step(&[3.0], &mut out).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out[0], 11.0);
}
