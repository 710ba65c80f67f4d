//! The streaming TCN: a hand-computed tiny net, equality with an independent whole-sequence
//! pass in f64, reset, exact standardisation, shape errors, and no allocation per step.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::Arc;

use tatic_core::tcn::{
    TcnStream, TcnWeights, Tensor, OUT_DIR, OUT_LEN, OUT_MAG, OUT_OP, OUT_SAF, OUT_SPD, OUT_TGT,
};
use tatic_core::Error;

/// Counts allocations per thread, so tests running beside each other do not disturb a count.
struct Counting;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|a| a.set(a.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Owned tensors by name; `view` borrows them the way the bindings do.
#[derive(Clone, Default)]
struct Net {
    t: BTreeMap<String, (Vec<f32>, Vec<usize>)>,
}

impl Net {
    fn put(&mut self, name: &str, shape: &[usize], data: Vec<f32>) {
        assert_eq!(data.len(), shape.iter().product::<usize>());
        self.t.insert(name.to_string(), (data, shape.to_vec()));
    }

    fn view(&self) -> BTreeMap<String, Tensor<'_>> {
        self.t.iter().map(|(k, (d, s))| (k.clone(), Tensor { data: d, shape: s })).collect()
    }

    fn get(&self, name: &str) -> &[f32] {
        &self.t[name].0
    }

    fn build(&self, k: usize, dil: &[usize]) -> Result<TcnWeights, Error> {
        TcnWeights::new(&self.view(), k, dil)
    }
}

/// xorshift64*: deterministic weights without a dependency.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40;
        (v as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.uniform() * scale).collect()
    }
}

fn random_net(seed: u64, d: usize, c: usize, k: usize, blocks: usize, neck: (usize, usize)) -> Net {
    let mut r = Rng(seed);
    let mut n = Net::default();
    let dense = |n: &mut Net, r: &mut Rng, name: &str, rows: usize, cols: usize| {
        let s = 1.5 / (cols as f32).sqrt();
        n.put(&format!("{name}.w"), &[rows, cols], r.vec(rows * cols, s));
        n.put(&format!("{name}.b"), &[rows], r.vec(rows, 0.3));
    };
    dense(&mut n, &mut r, "enc1", c, d);
    dense(&mut n, &mut r, "enc2", c, c);
    for i in 0..blocks {
        for j in 1..=2 {
            let s = 1.5 / ((c * k) as f32).sqrt();
            n.put(&format!("block{i}.conv{j}.w"), &[c, c, k], r.vec(c * c * k, s));
            n.put(&format!("block{i}.conv{j}.b"), &[c], r.vec(c, 0.3));
        }
    }
    dense(&mut n, &mut r, "neck_cls", neck.0, c);
    dense(&mut n, &mut r, "neck_reg", neck.1, c);
    dense(&mut n, &mut r, "head_op", 5, neck.0);
    dense(&mut n, &mut r, "head_tgt", 2, neck.0);
    dense(&mut n, &mut r, "head_dir", 3, neck.1);
    dense(&mut n, &mut r, "head_scalar", 3, neck.1);
    n
}

/// Independent reference: the whole causal sequence at once, in f64, straight from the
/// (C_out, C_in, k) layout with zero padding before t = 0. Returns per step the OUT_LEN outputs.
fn full_pass(n: &Net, k: usize, dil: &[usize], xs: &[Vec<f32>]) -> Vec<Vec<f64>> {
    let lin = |name: &str, x: &[f64]| -> Vec<f64> {
        let (w, b) = (n.get(&format!("{name}.w")), n.get(&format!("{name}.b")));
        (0..b.len())
            .map(|o| b[o] as f64 + (0..x.len()).map(|i| w[o * x.len() + i] as f64 * x[i]).sum::<f64>())
            .collect()
    };
    let relu = |v: Vec<f64>| -> Vec<f64> { v.into_iter().map(|a| a.max(0.0)).collect() };
    let mut h: Vec<Vec<f64>> = xs
        .iter()
        .map(|x| {
            let x: Vec<f64> = x.iter().map(|&v| v as f64).collect();
            relu(lin("enc2", &relu(lin("enc1", &x))))
        })
        .collect();
    let c = h[0].len();
    for (i, &d) in dil.iter().enumerate() {
        let res = h.clone();
        for j in 1..=2 {
            let (w, b) = (n.get(&format!("block{i}.conv{j}.w")), n.get(&format!("block{i}.conv{j}.b")));
            h = (0..h.len())
                .map(|t| {
                    relu(
                        (0..c)
                            .map(|o| {
                                let mut s = b[o] as f64;
                                for tap in 0..k {
                                    let back = (k - 1 - tap) * d;
                                    if t >= back {
                                        for ci in 0..c {
                                            s += w[(o * c + ci) * k + tap] as f64 * h[t - back][ci];
                                        }
                                    }
                                }
                                s
                            })
                            .collect(),
                    )
                })
                .collect();
        }
        for (ht, rt) in h.iter_mut().zip(&res) {
            for (a, r) in ht.iter_mut().zip(rt) {
                *a = (*a + r).max(0.0);
            }
        }
    }
    h.iter()
        .map(|ht| {
            let hc = relu(lin("neck_cls", ht));
            let hr = relu(lin("neck_reg", ht));
            let dir = lin("head_dir", &hr);
            let norm = dir.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-6);
            let mut out = lin("head_op", &hc);
            out.extend(lin("head_tgt", &hc));
            out.extend(dir.iter().map(|v| v / norm));
            out.extend(lin("head_scalar", &hr).iter().map(|v| 1.0 / (1.0 + (-v).exp())));
            out
        })
        .collect()
}

fn eye(n: usize) -> Vec<f32> {
    (0..n * n).map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 }).collect()
}

/// D = C = 2, k = 2, one block with dilation 1; every number below is worked out by hand.
fn tiny() -> Net {
    let mut n = Net::default();
    n.put("enc1.w", &[2, 2], eye(2));
    n.put("enc1.b", &[2], vec![0.0; 2]);
    n.put("enc2.w", &[2, 2], eye(2));
    n.put("enc2.b", &[2], vec![0.0; 2]);
    // conv1: out_o = h_o[t-1] + h_o[t] + b_o; layout (C_out, C_in, k), tap 0 oldest.
    n.put("block0.conv1.w", &[2, 2, 2], vec![1., 1., 0., 0., 0., 0., 1., 1.]);
    n.put("block0.conv1.b", &[2], vec![0.0, -1.0]);
    // conv2: out_o = 2 u_o[t] (the newest tap only).
    n.put("block0.conv2.w", &[2, 2, 2], vec![0., 2., 0., 0., 0., 0., 0., 2.]);
    n.put("block0.conv2.b", &[2], vec![0.0; 2]);
    n.put("neck_cls.w", &[1, 2], vec![1.0, 0.0]);
    n.put("neck_cls.b", &[1], vec![0.0]);
    n.put("neck_reg.w", &[1, 2], vec![0.0, 1.0]);
    n.put("neck_reg.b", &[1], vec![0.0]);
    n.put("head_op.w", &[5, 1], vec![1., 2., 3., 4., 5.]);
    n.put("head_op.b", &[5], vec![0., 0., 0., 0., -1.]);
    n.put("head_tgt.w", &[2, 1], vec![1., -1.]);
    n.put("head_tgt.b", &[2], vec![0.0; 2]);
    n.put("head_dir.w", &[3, 1], vec![3., 0., 4.]);
    n.put("head_dir.b", &[3], vec![0.0; 3]);
    n.put("head_scalar.w", &[3, 1], vec![0., 1., -1.]);
    n.put("head_scalar.b", &[3], vec![0.0; 3]);
    n
}

fn sig(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

fn close(got: &[f32], want: &[f32], tol: f32) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= tol, "output {i}: got {g}, want {w} ({got:?})");
    }
}

#[test]
fn tiny_net_gives_the_hand_computed_outputs() {
    let w = tiny().build(2, &[1]).unwrap();
    assert_eq!((w.dim(), w.channels(), w.receptive_field()), (2, 2, 3));
    let mut s = TcnStream::new(Arc::new(w));
    let mut out = [0.0f32; OUT_LEN];
    // (input, block output [hc, hr]) per step, from the comments in `tiny`.
    let steps: [([f32; 2], [f32; 2]); 3] =
        [([1.0, 2.0], [3.0, 4.0]), ([3.0, -1.0], [11.0, 2.0]), ([-5.0, -5.0], [6.0, 0.0])];
    for (x, [hc, hr]) in steps {
        s.step(&x, &mut out).unwrap();
        let op = [hc, 2.0 * hc, 3.0 * hc, 4.0 * hc, 5.0 * hc - 1.0];
        close(&out[OUT_OP..OUT_TGT], &op, 1e-6);
        close(&out[OUT_TGT..OUT_DIR], &[hc, -hc], 1e-6);
        // dir = (3, 0, 4) hr / |.|; hr = 0 gives the zero vector (norm clamped at 1e-6).
        let dir = if hr > 0.0 { [0.6, 0.0, 0.8] } else { [0.0; 3] };
        close(&out[OUT_DIR..OUT_MAG], &dir, 1e-6);
        close(&out[OUT_MAG..=OUT_SAF], &[0.5, sig(hr), sig(-hr)], 1e-6);
        assert_eq!(out[OUT_SPD], sig(hr));
    }
    assert_eq!(s.steps(), 3);
}

#[test]
fn stream_equals_the_whole_sequence_pass_beyond_the_receptive_field() {
    // C = 20: rows are not a multiple of the 16 accumulator lanes, so the tail path runs too.
    let (d, k, dil) = (5, 3, [1, 2, 4]);
    let net = random_net(7, d, 20, k, dil.len(), (6, 4));
    let w = Arc::new(net.build(k, &dil).unwrap());
    assert_eq!(w.receptive_field(), 29);
    let mut r = Rng(99);
    let xs: Vec<Vec<f32>> = (0..80).map(|_| r.vec(d, 2.0)).collect();
    let want = full_pass(&net, k, &dil, &xs);
    let mut s = TcnStream::new(w);
    let mut out = [0.0f32; OUT_LEN];
    let mut worst = 0.0f64;
    for (x, ref_t) in xs.iter().zip(&want) {
        s.step(x, &mut out).unwrap();
        for (g, w) in out.iter().zip(ref_t) {
            worst = worst.max((*g as f64 - w).abs());
        }
    }
    assert!(worst < 1e-5, "max abs difference {worst}");
}

#[test]
fn reset_restores_the_initial_state() {
    let net = random_net(3, 4, 16, 3, 2, (5, 5));
    let mut s = TcnStream::new(Arc::new(net.build(3, &[1, 2]).unwrap()));
    let mut r = Rng(5);
    let xs: Vec<Vec<f32>> = (0..20).map(|_| r.vec(4, 1.0)).collect();
    let run = |s: &mut TcnStream| -> Vec<[f32; OUT_LEN]> {
        xs.iter()
            .map(|x| {
                let mut o = [0.0; OUT_LEN];
                s.step(x, &mut o).unwrap();
                o
            })
            .collect()
    };
    let first = run(&mut s);
    s.reset();
    assert_eq!(s.steps(), 0);
    assert_eq!(run(&mut s), first); // bit for bit
}

#[test]
fn standardisation_is_exactly_the_f64_path() {
    let d = 4;
    let net = random_net(11, d, 16, 3, 1, (4, 4));
    let mean = [0.5, -2.0, 10.0, 0.0];
    let std = [0.035, 3.0, 0.7, 1.0];
    let plain = Arc::new(net.build(3, &[1]).unwrap());
    let stdz = Arc::new(net.build(3, &[1]).unwrap().with_standardization(&mean, &std).unwrap());
    assert!(stdz.has_standardization() && !plain.has_standardization());
    let (mut a, mut b) = (TcnStream::new(plain), TcnStream::new(stdz));
    let (mut oa, mut ob) = ([0.0f32; OUT_LEN], [0.0f32; OUT_LEN]);
    for t in 0..10 {
        let raw: Vec<f64> = (0..d).map(|i| mean[i] + std[i] * ((t * 7 + i) as f64 * 0.37).sin()).collect();
        // What tatic.intent.api does: (x - mean) * (1 / std) in float64, then float32.
        let z: Vec<f32> = (0..d).map(|i| ((raw[i] - mean[i]) * (1.0 / std[i])) as f32).collect();
        a.step(&z, &mut oa).unwrap();
        b.step_f64(&raw, &mut ob).unwrap();
        assert_eq!(oa, ob);
    }
}

#[test]
fn steps_do_not_allocate() {
    let net = random_net(1, 19, 32, 3, 3, (8, 8));
    let mut s = TcnStream::new(Arc::new(
        net.build(3, &[1, 2, 4]).unwrap().with_standardization(&[0.0; 19], &[1.0; 19]).unwrap(),
    ));
    let (x32, x64, mut out) = ([0.25f32; 19], [0.5f64; 19], [0.0f32; OUT_LEN]);
    let before = ALLOCS.with(Cell::get);
    drop(std::hint::black_box(vec![0u8; 16]));
    assert_eq!(ALLOCS.with(Cell::get), before + 1, "the counter does not count");
    let before = before + 1;
    for _ in 0..50 {
        s.step(&x32, &mut out).unwrap();
        s.step_f64(&x64, &mut out).unwrap();
    }
    s.reset();
    assert_eq!(ALLOCS.with(Cell::get), before);
}

fn weights_error(net: &Net, k: usize, dil: &[usize], needle: &str) {
    match net.build(k, dil) {
        Ok(_) => panic!("accepted weights that should fail with '{needle}'"),
        Err(e) => assert!(e.to_string().contains(needle), "'{e}' does not say '{needle}'"),
    }
}

#[test]
fn bad_weights_are_errors() {
    let good = random_net(2, 3, 8, 3, 2, (4, 4));
    good.build(3, &[1, 2]).unwrap();
    let mut n = good.clone();
    n.put("enc2.w", &[8, 7], vec![0.0; 56]);
    weights_error(&n, 3, &[1, 2], "'enc2.w' has shape [8, 7], expected [8, 8]");
    let mut n = good.clone();
    n.put("block1.conv2.w", &[8, 8, 2], vec![0.0; 128]);
    weights_error(&n, 3, &[1, 2], "'block1.conv2.w' has shape [8, 8, 2]");
    weights_error(&good, 2, &[1, 2], "expected [8, 8, 2]"); // kernel does not match
    let mut n = good.clone();
    n.put("head_op.w", &[4, 4], vec![0.0; 16]);
    weights_error(&n, 3, &[1, 2], "'head_op.w' has shape [4, 4], expected [5, 4]");
    let mut n = good.clone();
    n.t.remove("neck_reg.b");
    weights_error(&n, 3, &[1, 2], "missing tensor 'neck_reg.b'");
    weights_error(&good, 3, &[1, 2, 4], "missing tensor 'block2.conv1.w'");
    weights_error(&good, 3, &[1], "not part of a 1-block TCN");
    weights_error(&good, 0, &[1, 2], "kernel size");
    weights_error(&good, 3, &[1, 0], "dilations must be >= 1");
    let mut n = good.clone();
    let mut w = n.get("enc1.w").to_vec();
    w[4] = f32::NAN;
    n.put("enc1.w", &[8, 3], w);
    weights_error(&n, 3, &[1, 2], "NaN or Inf");
    let mut n = good.clone();
    n.put("enc1.b", &[8, 1], vec![0.0; 8]);
    weights_error(&n, 3, &[1, 2], "'enc1.b' has shape [8, 1], expected [8]");
    // A shape that claims more values than the data holds is caught, not read past.
    let mut map = good.view();
    let short = [0.0f32; 3];
    map.insert("enc1.b".into(), Tensor { data: &short, shape: &[8] });
    assert!(TcnWeights::new(&map, 3, &[1, 2]).unwrap_err().to_string().contains("holds 3 values"));
}

#[test]
fn bad_inputs_are_errors() {
    let w = random_net(2, 3, 8, 3, 1, (4, 4)).build(3, &[1]).unwrap();
    for (mean, std, needle) in [
        (vec![0.0; 2], vec![1.0; 3], "mean: expected 3 values, got 2"),
        (vec![0.0; 3], vec![1.0, 0.0, 1.0], "std must be > 0"),
        (vec![0.0, f64::NAN, 0.0], vec![1.0; 3], "mean contains NaN"),
    ] {
        let e = w.clone().with_standardization(&mean, &std).unwrap_err().to_string();
        assert!(e.contains(needle), "'{e}' does not say '{needle}'");
    }
    let mut s = TcnStream::new(Arc::new(w));
    let mut out = [0.0f32; OUT_LEN];
    assert!(s.step(&[0.0; 4], &mut out).unwrap_err().to_string().contains("x: expected 3"));
    assert!(s.step_f64(&[0.0; 2], &mut out).is_err());
    assert!(s.step(&[0.0; 3], &mut [0.0; 12]).unwrap_err().to_string().contains("out: expected 13"));
    assert_eq!(s.steps(), 0); // a refused step leaves the state alone
}

/// An independent half rounding, in f64: the nearest multiple of the binary16 spacing at |v|
/// (2^(e-10) for a normal half, 2^-24 below 2^-14), ties to even.
fn round_half_f64(v: f32) -> f32 {
    let a = (v as f64).abs();
    let spacing = if a < 2f64.powi(-14) { 2f64.powi(-24) } else { 2f64.powi(a.log2().floor() as i32 - 10) };
    ((v as f64 / spacing).round_ties_even() * spacing) as f32
}

fn map_convs(mut net: Net, f: impl Fn(f32) -> f32) -> Net {
    for (name, (d, _)) in net.t.iter_mut() {
        if name.contains(".conv") && name.ends_with(".w") {
            d.iter_mut().for_each(|v| *v = f(*v));
        }
    }
    net
}

fn outputs(w: Arc<TcnWeights>, xs: &[Vec<f32>]) -> Vec<[f32; OUT_LEN]> {
    let mut s = TcnStream::new(w);
    xs.iter()
        .map(|x| {
            let mut o = [0.0f32; OUT_LEN];
            s.step(x, &mut o).unwrap();
            o
        })
        .collect()
}

#[test]
fn half_convs_are_the_float32_kernel_on_the_rounded_weights_bit_for_bit() {
    // C = 20 runs the lanes' tail too; C = 128 is the shipped width. Weights far off the half
    // grid (uniform, scaled by 1 / sqrt(fan-in)), rounded here independently, in f64.
    let (d, k, dil) = (7, 3, [1, 2, 4]);
    for (c, seed) in [(20, 4), (128, 8)] {
        let net = random_net(seed, d, c, k, dil.len(), (6, 4));
        let rounded = map_convs(net.clone(), round_half_f64);
        let mut r = Rng(seed + 1);
        let xs: Vec<Vec<f32>> = (0..60).map(|_| r.vec(d, 2.0)).collect();
        let half = Arc::new(net.build(k, &dil).unwrap().with_half_convs().unwrap());
        assert!(half.half_convs());
        let want = outputs(Arc::new(rounded.build(k, &dil).unwrap()), &xs);
        assert_eq!(outputs(half.clone(), &xs), want, "C = {c}");
        // Rounding a half-valued model again changes nothing.
        let again = Arc::new(rounded.build(k, &dil).unwrap().with_half_convs().unwrap());
        assert_eq!(outputs(again, &xs), want, "C = {c}, rounded twice");
        // And the rounding is small but real: the float32 weights give other, close outputs.
        let full = outputs(Arc::new(net.build(k, &dil).unwrap()), &xs);
        let worst = full
            .iter()
            .flatten()
            .zip(want.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst > 0.0 && worst < 2e-2, "C = {c}: half vs float32 weights differ by {worst}");
    }
}

#[test]
fn half_convs_halve_the_convolution_bytes_where_the_cpu_converts_halves() {
    let (c, k) = (32, 3);
    let net = random_net(2, 5, c, k, 2, (8, 8));
    let full = net.build(k, &[1, 2]).unwrap();
    let bytes = full.weight_bytes();
    let half = full.with_half_convs().unwrap();
    let conv_values = 4 * c * c * k; // two blocks of two convolutions
    #[cfg(target_arch = "x86_64")]
    let hardware = std::arch::is_x86_feature_detected!("avx") && std::arch::is_x86_feature_detected!("f16c");
    #[cfg(not(target_arch = "x86_64"))]
    let hardware = false;
    let saved = if hardware { conv_values * 2 } else { 0 };
    assert_eq!(half.weight_bytes(), bytes - saved);
}

#[test]
fn half_convs_reject_weights_beyond_the_half_range() {
    let net = random_net(6, 4, 16, 3, 1, (4, 4));
    for (v, ok) in
        [(65504.0f32, true), (-65519.0, true), (65520.0, false), (1e6, false), (f32::MIN_POSITIVE, true)]
    {
        let mut bad = net.clone();
        bad.t.get_mut("block0.conv2.w").unwrap().0[5] = v;
        match bad.build(3, &[1]).unwrap().with_half_convs() {
            Ok(_) => assert!(ok, "{v} accepted"),
            Err(e) => {
                assert!(!ok, "{v} rejected: {e}");
                assert!(e.to_string().contains("block0.conv2.w") && e.to_string().contains("half"), "{e}");
            }
        }
    }
}

#[test]
fn half_steps_do_not_allocate() {
    let net = random_net(1, 19, 32, 3, 3, (8, 8));
    let mut s = TcnStream::new(Arc::new(net.build(3, &[1, 2, 4]).unwrap().with_half_convs().unwrap()));
    let (x32, mut out) = ([0.25f32; 19], [0.0f32; OUT_LEN]);
    s.step(&x32, &mut out).unwrap();
    let before = ALLOCS.with(Cell::get);
    for _ in 0..50 {
        s.step(&x32, &mut out).unwrap();
    }
    assert_eq!(ALLOCS.with(Cell::get), before);
}
