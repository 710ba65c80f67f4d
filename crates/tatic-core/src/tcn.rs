//! Streaming step of the intent TCN (paper Eq. 18-20) on BN-folded float32 weights.
//!
//! The reference is `python/tatic/intent/stream.py` (numpy), itself tested equal to the torch
//! model: encoder (two linear + ReLU), L residual blocks of two causal dilated convolutions
//! (ReLU after each, then ReLU(x + h)), last-step pooling, the two necks and the heads. One
//! `step` is one semantic step; each convolution keeps a ring of its last (k-1) d + 1 inputs,
//! so the output at step t equals the whole-sequence causal pass at t.
//!
//! [`TcnWeights`] is immutable and shared; a [`TcnStream`] is the state of one sequence. All
//! buffers are sized at construction: `step` never allocates. The matvecs use row-major
//! weights and a fixed number of independent f32 accumulators, which the compiler turns into
//! SIMD without `-C target-cpu` (and without FMA, so results do not depend on the machine).
//!
//! [`TcnWeights::with_half_convs`] rounds the convolution weights (98 % of the bytes of the
//! shipped model) to IEEE half precision. Where the CPU converts halves in hardware (x86-64
//! with F16C) they are then stored as halves: one step reads half the bytes, which is what
//! bounds it (the float32 weights do not fit the per-core L2 cache). Elsewhere the rounded
//! values are stored as float32. Either way the products and the order of the sums are those
//! of the float32 kernel on the rounded weights, so the outputs are the same bits on every
//! machine; only the speed differs.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::error::{Error, Result};

/// Operators (Guide, Yield, Slow, Stop, Switch) and candidate targets the heads score.
pub const N_OPERATORS: usize = 5;
pub const N_TARGETS: usize = 2;

/// Layout of the flat output of [`TcnStream::step`]: operator logits, target logits, the unit
/// Guide direction, then the sigmoid scalars magnitude, speed scale and safety margin.
pub const OUT_OP: usize = 0;
pub const OUT_TGT: usize = OUT_OP + N_OPERATORS;
pub const OUT_DIR: usize = OUT_TGT + N_TARGETS;
pub const OUT_MAG: usize = OUT_DIR + 3;
pub const OUT_SPD: usize = OUT_MAG + 1;
pub const OUT_SAF: usize = OUT_SPD + 1;
pub const OUT_LEN: usize = OUT_SAF + 1;

/// A borrowed tensor: row-major data and its shape (as numpy or safetensors hold it).
#[derive(Clone, Copy, Debug)]
pub struct Tensor<'a> {
    pub data: &'a [f32],
    pub shape: &'a [usize],
}

/// Independent accumulators per dot product: 16 f32 lanes fill four SSE or two AVX registers,
/// enough to hide the add latency, and 128-channel rows split into them evenly.
const LANES: usize = 16;

fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        // As arrays the lane loop has no bounds checks and becomes SIMD; as slices LLVM keeps
        // it scalar. The conversion cannot fail on `chunks_exact` chunks.
        let (Ok(x), Ok(y)) = (<&[f32; LANES]>::try_from(x), <&[f32; LANES]>::try_from(y)) else {
            continue;
        };
        for l in 0..LANES {
            acc[l] += x[l] * y[l];
        }
    }
    // A plain sequential sum of the lanes: a pairwise tree looks more accurate but makes LLVM
    // vectorise the loop above two lanes wide (half the speed); 16 partial sums of a
    // few hundred products each lose nothing measurable either way.
    let mut s = 0.0f32;
    for v in acc {
        s += v;
    }
    let tail: f32 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    s + tail
}

/// The largest finite half, 65504.
const HALF_MAX: f32 = 65504.0;

/// f32 -> IEEE binary16 bits, rounded to nearest even (as numpy's `astype(float16)`); `None`
/// for a NaN or a value that would round to infinity.
fn half_bits(v: f32) -> Option<u16> {
    let x = v.to_bits();
    let sign = ((x >> 16) & 0x8000) as u16;
    let a = x & 0x7fff_ffff;
    if a > 0x7f80_0000 {
        return None;
    }
    let mag = if a < 113 << 23 {
        // Subnormal or zero as a half: an add of 0.5 aligns the 10 mantissa bits at the
        // bottom of the float, and the FPU's round-to-nearest-even rounds them.
        let magic = f32::from_bits(126 << 23);
        (((f32::from_bits(a) + magic).to_bits()) - (126 << 23)) as u16
    } else if a >= 143 << 23 {
        return None; // >= 65536
    } else {
        let odd = (a >> 13) & 1;
        // Rebias the exponent (127 -> 15) and round the 13 dropped bits, ties to even.
        ((a - ((127 - 15) << 23) + 0xfff + odd) >> 13) as u16
    };
    if mag >= 0x7c00 {
        return None;
    }
    Some(sign | mag)
}

/// IEEE binary16 bits -> f32 (exact; finite halves only, as [`half_bits`] makes).
fn half_value(h: u16) -> f32 {
    let (e, m) = (u32::from((h >> 10) & 0x1f), u32::from(h & 0x3ff));
    let mag = if e == 0 {
        m as f32 * f32::from_bits(103 << 23) // m * 2^-24, a subnormal half
    } else {
        f32::from_bits(((e + 112) << 23) | (m << 13))
    };
    if h & 0x8000 != 0 {
        -mag
    } else {
        mag
    }
}

/// `dot` with `a` held as halves: the same 16 lanes, the same products, the same sums.
///
/// # Safety
/// The CPU must have AVX and F16C (`HalfRows` is only built where it does).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,f16c")]
unsafe fn dot_half(a: &[u16], b: &[f32]) -> f32 {
    use std::arch::x86_64::{
        __m128i, _mm256_add_ps, _mm256_cvtph_ps, _mm256_loadu_ps, _mm256_mul_ps, _mm256_setzero_ps,
        _mm256_storeu_ps, _mm_loadu_si128,
    };
    let n = a.len().min(b.len());
    let full = n / LANES * LANES;
    let (mut lo, mut hi) = (_mm256_setzero_ps(), _mm256_setzero_ps());
    let mut i = 0;
    while i < full {
        // SAFETY: i + 16 <= full <= len of both slices; unaligned loads.
        unsafe {
            let wa = _mm256_cvtph_ps(_mm_loadu_si128(a.as_ptr().add(i).cast::<__m128i>()));
            let wb = _mm256_cvtph_ps(_mm_loadu_si128(a.as_ptr().add(i + 8).cast::<__m128i>()));
            lo = _mm256_add_ps(lo, _mm256_mul_ps(wa, _mm256_loadu_ps(b.as_ptr().add(i))));
            hi = _mm256_add_ps(hi, _mm256_mul_ps(wb, _mm256_loadu_ps(b.as_ptr().add(i + 8))));
        }
        i += LANES;
    }
    let mut acc = [0.0f32; LANES];
    // SAFETY: acc holds 16 floats.
    unsafe {
        _mm256_storeu_ps(acc.as_mut_ptr(), lo);
        _mm256_storeu_ps(acc.as_mut_ptr().add(8), hi);
    }
    let mut s = 0.0f32;
    for v in acc {
        s += v;
    }
    let tail: f32 = a[full..n].iter().zip(&b[full..n]).map(|(&x, y)| half_value(x) * y).sum();
    s + tail
}

/// Whether this CPU converts halves in hardware (then half weights are stored as halves).
fn half_in_hardware() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx") && std::arch::is_x86_feature_detected!("f16c")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// ReLU that keeps NaN (as numpy's `maximum` does): a non-finite input must show in the
/// output, where the daemon's bounds catch it, not turn into a plausible zero.
#[inline]
fn relu(v: f32) -> f32 {
    if v < 0.0 {
        0.0
    } else {
        v
    }
}

fn relu_all(xs: &mut [f32]) {
    for v in xs {
        *v = relu(*v);
    }
}

/// y = W x + b with W (rows, cols) row-major, held as float32 (`w`) or, after
/// [`Dense::round_to_half`] on a CPU with F16C, as halves (`half`, and `w` empty).
#[derive(Clone, Debug)]
struct Dense {
    w: Vec<f32>,
    half: Vec<u16>,
    b: Vec<f32>,
    rows: usize,
    cols: usize,
}

impl Dense {
    fn new(w: Vec<f32>, b: Vec<f32>, rows: usize, cols: usize) -> Self {
        Self { w, half: Vec::new(), b, rows, cols }
    }

    fn apply(&self, x: &[f32], y: &mut [f32]) {
        debug_assert!(x.len() == self.cols && y.len() == self.rows);
        #[cfg(target_arch = "x86_64")]
        if !self.half.is_empty() {
            for ((yo, row), bo) in y.iter_mut().zip(self.half.chunks_exact(self.cols)).zip(&self.b) {
                // SAFETY: `half` is only filled where `half_in_hardware()` holds.
                *yo = unsafe { dot_half(row, x) } + bo;
            }
            return;
        }
        for ((yo, row), bo) in y.iter_mut().zip(self.w.chunks_exact(self.cols)).zip(&self.b) {
            *yo = dot(row, x) + bo;
        }
    }

    /// The weights rounded to halves (nearest even); stored as halves where `hardware`.
    fn round_to_half(&mut self, name: &str, hardware: bool) -> Result<()> {
        let bits = self.w.iter().map(|&v| half_bits(v)).collect::<Option<Vec<u16>>>().ok_or_else(|| {
            Error::Weights(format!(
                "{name}: a weight beyond the half-precision range (|w| > {HALF_MAX}); keep this \
                     model in float32"
            ))
        })?;
        if hardware {
            self.half = bits;
            self.w = Vec::new();
        } else {
            self.w = bits.into_iter().map(half_value).collect();
        }
        Ok(())
    }

    /// Bytes of weight storage.
    fn weight_bytes(&self) -> usize {
        self.w.len() * 4 + self.half.len() * 2
    }

    /// Rows stacked below each other: one matvec where two layers read the same input.
    fn stack(a: Dense, b: Dense) -> Dense {
        debug_assert_eq!(a.cols, b.cols);
        let (mut w, mut bias) = (a.w, a.b);
        w.extend(b.w);
        bias.extend(b.b);
        Dense::new(w, bias, a.rows + b.rows, a.cols)
    }
}

/// A causal dilated convolution with its weights laid out (C_out, k, C_in): the k taps of a
/// row, oldest first, are contiguous, so one step is one matvec over the gathered taps.
#[derive(Clone, Debug)]
struct Conv {
    lin: Dense,
    dilation: usize,
}

impl Conv {
    /// Rows of input history the ring must hold: the current input and (k-1) d before it.
    fn ring_len(&self, k: usize) -> usize {
        (k - 1) * self.dilation + 1
    }
}

/// Input standardisation z = (x - mean) / std, done in f64 as the numpy path does
/// (`(x - mean) * (1 / std)`, then cast), so the result is bit-identical to that path.
/// Folding it into enc1 instead would save D subtractions but change the rounding (and
/// amplify it for features with a tiny std), so it is kept as a separate exact step.
#[derive(Clone, Debug)]
struct Standardize {
    mean: Vec<f64>,
    inv_std: Vec<f64>,
}

/// The BN-folded weights of one trained TCN, checked for shape and finiteness.
#[derive(Clone, Debug)]
pub struct TcnWeights {
    enc1: Dense,
    enc2: Dense,
    /// Per block, its two convolutions.
    blocks: Vec<[Conv; 2]>,
    /// neck_cls and neck_reg stacked: (n_cls + n_reg, C).
    neck: Dense,
    n_cls: usize,
    /// head_op and head_tgt stacked: (5 + 2, n_cls).
    cls: Dense,
    /// head_dir and head_scalar stacked: (3 + 3, n_reg).
    reg: Dense,
    kernel: usize,
    standardize: Option<Standardize>,
    /// Convolution weights rounded to halves ([`TcnWeights::with_half_convs`]).
    half_convs: bool,
}

/// The tensors by name, each taken at most once, so names nobody asked for can be reported.
struct Tensors<'m, 'a> {
    map: &'m BTreeMap<String, Tensor<'a>>,
    used: Vec<&'m str>,
}

impl<'m, 'a> Tensors<'m, 'a> {
    fn get(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let (key, t) =
            self.map.get_key_value(name).ok_or_else(|| Error::Weights(format!("missing tensor '{name}'")))?;
        if t.shape != shape {
            return Err(Error::Weights(format!(
                "tensor '{name}' has shape {:?}, expected {shape:?}",
                t.shape
            )));
        }
        let n: usize = shape.iter().product();
        if t.data.len() != n {
            return Err(Error::Weights(format!(
                "tensor '{name}' holds {} values for shape {shape:?}",
                t.data.len()
            )));
        }
        if !t.data.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite(format!("tensor '{name}'")));
        }
        self.used.push(key.as_str());
        Ok(t.data.to_vec())
    }

    /// 2-D shape of a tensor without taking it (to learn the layer sizes).
    fn dims2(&self, name: &str) -> Result<(usize, usize)> {
        match self.map.get(name).map(|t| t.shape) {
            Some([r, c]) => Ok((*r, *c)),
            Some(s) => Err(Error::Weights(format!("tensor '{name}' has shape {s:?}, expected 2-D"))),
            None => Err(Error::Weights(format!("missing tensor '{name}'"))),
        }
    }

    fn dense(&mut self, name: &str, rows: usize, cols: usize) -> Result<Dense> {
        let w = self.get(&format!("{name}.w"), &[rows, cols])?;
        let b = self.get(&format!("{name}.b"), &[rows])?;
        Ok(Dense::new(w, b, rows, cols))
    }

    fn conv(&mut self, name: &str, c: usize, k: usize, dilation: usize) -> Result<Conv> {
        let w = self.get(&format!("{name}.w"), &[c, c, k])?;
        let b = self.get(&format!("{name}.b"), &[c])?;
        // (C_out, C_in, k) -> (C_out, k, C_in): tap j of input channel i moves to j * C + i.
        let mut flat = vec![0.0f32; c * k * c];
        for o in 0..c {
            for i in 0..c {
                for j in 0..k {
                    flat[(o * k + j) * c + i] = w[(o * c + i) * k + j];
                }
            }
        }
        Ok(Conv { lin: Dense::new(flat, b, c, k * c), dilation })
    }

    fn check_all_used(&self) -> Result<()> {
        let extra: Vec<&str> =
            self.map.keys().map(String::as_str).filter(|k| !self.used.contains(k)).collect();
        if extra.is_empty() {
            Ok(())
        } else {
            Err(Error::Weights(format!(
                "tensors {extra:?} are not part of a {}-block TCN (do the dilations match the \
                 weights?)",
                self.used.iter().filter(|k| k.ends_with("conv1.w")).count()
            )))
        }
    }
}

impl TcnWeights {
    /// Builds the kernel from the tensors `net.export_inference` writes (`enc1.w`, `enc1.b`,
    /// `enc2.*`, `block{i}.conv{1,2}.*`, `neck_cls.*`, `neck_reg.*`, `head_op.*`,
    /// `head_tgt.*`, `head_dir.*`, `head_scalar.*`), with conv kernel size `kernel` and one
    /// dilation per block. Every shape is checked; a missing or unexpected tensor is an error.
    pub fn new(tensors: &BTreeMap<String, Tensor<'_>>, kernel: usize, dilations: &[usize]) -> Result<Self> {
        if kernel == 0 {
            return Err(Error::Weights("kernel size must be >= 1".into()));
        }
        if let Some(d) = dilations.iter().find(|&&d| d == 0) {
            return Err(Error::Weights(format!("dilations must be >= 1, got {d}")));
        }
        let mut t = Tensors { map: tensors, used: Vec::new() };
        let (h, d_in) = t.dims2("enc1.w")?;
        let (c, _) = t.dims2("enc2.w")?;
        let (n_cls, _) = t.dims2("neck_cls.w")?;
        let (n_reg, _) = t.dims2("neck_reg.w")?;
        if h == 0 || c == 0 || d_in == 0 || n_cls == 0 || n_reg == 0 {
            return Err(Error::Weights("layer sizes must be >= 1".into()));
        }
        let enc1 = t.dense("enc1", h, d_in)?;
        let enc2 = t.dense("enc2", c, h)?;
        let mut blocks = Vec::with_capacity(dilations.len());
        for (i, &d) in dilations.iter().enumerate() {
            blocks.push([
                t.conv(&format!("block{i}.conv1"), c, kernel, d)?,
                t.conv(&format!("block{i}.conv2"), c, kernel, d)?,
            ]);
        }
        let neck = Dense::stack(t.dense("neck_cls", n_cls, c)?, t.dense("neck_reg", n_reg, c)?);
        let cls =
            Dense::stack(t.dense("head_op", N_OPERATORS, n_cls)?, t.dense("head_tgt", N_TARGETS, n_cls)?);
        let reg = Dense::stack(t.dense("head_dir", 3, n_reg)?, t.dense("head_scalar", 3, n_reg)?);
        t.check_all_used()?;
        Ok(Self { enc1, enc2, blocks, neck, n_cls, cls, reg, kernel, standardize: None, half_convs: false })
    }

    /// The convolution weights rounded to IEEE half precision (nearest even, as numpy's
    /// `astype(float16)`), stored as halves where the CPU converts them in hardware (see the
    /// module doc). A model whose convolution weights are halves already (its file stores
    /// them so) is unchanged by the rounding, so this kernel then equals one on the file's
    /// values. An error if a weight is beyond the half range (65504).
    pub fn with_half_convs(mut self) -> Result<Self> {
        let hardware = half_in_hardware();
        for (i, block) in self.blocks.iter_mut().enumerate() {
            for (j, conv) in block.iter_mut().enumerate() {
                conv.lin.round_to_half(&format!("block{i}.conv{}.w", j + 1), hardware)?;
            }
        }
        self.half_convs = true;
        Ok(self)
    }

    /// Whether the convolution weights are rounded to halves.
    pub fn half_convs(&self) -> bool {
        self.half_convs
    }

    /// Bytes of weight matrices one step reads (biases and standardisation aside).
    pub fn weight_bytes(&self) -> usize {
        let convs: usize = self.blocks.iter().flatten().map(|c| c.lin.weight_bytes()).sum();
        convs
            + [&self.enc1, &self.enc2, &self.neck, &self.cls, &self.reg]
                .iter()
                .map(|d| d.weight_bytes())
                .sum::<usize>()
    }

    /// Adds the input standardisation (raw features in, see [`TcnStream::step_f64`]):
    /// mean finite, std finite and > 0, both of the input dimension.
    pub fn with_standardization(mut self, mean: &[f64], std: &[f64]) -> Result<Self> {
        let d = self.dim();
        for (what, v) in [("mean", mean), ("std", std)] {
            if v.len() != d {
                return Err(Error::Shape { what: what.into(), expected: d, got: v.len() });
            }
            crate::error::check_finite(what, v)?;
        }
        if let Some(s) = std.iter().find(|&&s| s <= 0.0) {
            return Err(Error::Input(format!("std must be > 0, got {s}")));
        }
        self.standardize =
            Some(Standardize { mean: mean.to_vec(), inv_std: std.iter().map(|s| 1.0 / s).collect() });
        Ok(self)
    }

    /// Input features D.
    pub fn dim(&self) -> usize {
        self.enc1.cols
    }

    /// Channels C of the temporal blocks.
    pub fn channels(&self) -> usize {
        self.enc2.rows
    }

    pub fn kernel(&self) -> usize {
        self.kernel
    }

    pub fn dilations(&self) -> Vec<usize> {
        self.blocks.iter().map(|b| b[0].dilation).collect()
    }

    /// Steps of input an output depends on: 1 + 2 (k-1) sum(d).
    pub fn receptive_field(&self) -> usize {
        1 + self.blocks.iter().map(|b| b[0].ring_len(self.kernel) - 1).sum::<usize>() * 2
    }

    pub fn has_standardization(&self) -> bool {
        self.standardize.is_some()
    }
}

/// One convolution's input history: `len` rows of C, written cyclically at `pos`.
#[derive(Clone, Debug)]
struct Ring {
    data: Vec<f32>,
    len: usize,
    pos: usize,
}

/// The state of one sequence: ring buffers and scratch, all sized at construction.
#[derive(Clone, Debug)]
pub struct TcnStream {
    w: Arc<TcnWeights>,
    rings: Vec<Ring>,
    x: Vec<f32>,
    enc: Vec<f32>,
    h: Vec<f32>,
    tmp: Vec<f32>,
    res: Vec<f32>,
    taps: Vec<f32>,
    neck: Vec<f32>,
    cls: Vec<f32>,
    reg: Vec<f32>,
    steps: u64,
}

impl TcnStream {
    pub fn new(w: Arc<TcnWeights>) -> Self {
        let (c, k) = (w.channels(), w.kernel);
        let rings = w
            .blocks
            .iter()
            .flatten()
            .map(|conv| {
                let len = conv.ring_len(k);
                Ring { data: vec![0.0; len * c], len, pos: 0 }
            })
            .collect();
        Self {
            rings,
            x: vec![0.0; w.dim()],
            enc: vec![0.0; w.enc1.rows],
            h: vec![0.0; c],
            tmp: vec![0.0; c],
            res: vec![0.0; c],
            taps: vec![0.0; k * c],
            neck: vec![0.0; w.neck.rows],
            cls: vec![0.0; w.cls.rows],
            reg: vec![0.0; w.reg.rows],
            steps: 0,
            w,
        }
    }

    pub fn weights(&self) -> &Arc<TcnWeights> {
        &self.w
    }

    /// Steps since construction or the last `reset`.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Back to the state before the first step (zero history, as the causal padding).
    pub fn reset(&mut self) {
        for r in &mut self.rings {
            r.data.fill(0.0);
            r.pos = 0;
        }
        self.steps = 0;
    }

    /// One step on a raw feature vector (f64): standardised first when the weights carry a
    /// standardisation, else only cast to f32. `out`: [`OUT_LEN`] values, see `OUT_*`.
    pub fn step_f64(&mut self, x: &[f64], out: &mut [f32]) -> Result<()> {
        check_io(self.w.dim(), x.len(), out.len())?;
        match &self.w.standardize {
            Some(s) => {
                for (((z, v), m), is) in self.x.iter_mut().zip(x).zip(&s.mean).zip(&s.inv_std) {
                    *z = ((v - m) * is) as f32;
                }
            }
            None => {
                for (z, v) in self.x.iter_mut().zip(x) {
                    *z = *v as f32;
                }
            }
        }
        self.advance(out);
        Ok(())
    }

    /// One step on an already standardised feature vector (the model's input units); any
    /// standardisation the weights carry is not applied. `out` as for [`Self::step_f64`].
    pub fn step(&mut self, x: &[f32], out: &mut [f32]) -> Result<()> {
        check_io(self.w.dim(), x.len(), out.len())?;
        self.x.copy_from_slice(x);
        self.advance(out);
        Ok(())
    }

    /// The step itself on `self.x`; lengths are checked by the callers.
    fn advance(&mut self, out: &mut [f32]) {
        let w = &*self.w;
        let k = w.kernel;
        let c = w.channels();
        w.enc1.apply(&self.x, &mut self.enc);
        relu_all(&mut self.enc);
        w.enc2.apply(&self.enc, &mut self.h);
        relu_all(&mut self.h);
        // One ring per convolution, made from the same blocks: pairs line up with blocks.
        for (block, pair) in w.blocks.iter().zip(self.rings.chunks_exact_mut(2)) {
            self.res.copy_from_slice(&self.h);
            for (conv, ring) in block.iter().zip(pair) {
                let p = ring.pos;
                ring.data[p * c..(p + 1) * c].copy_from_slice(&self.h);
                ring.pos = (p + 1) % ring.len;
                for j in 0..k {
                    // Tap j (oldest first) reads the input (k-1-j) d steps back.
                    let row = (p + ring.len - (k - 1 - j) * conv.dilation) % ring.len;
                    self.taps[j * c..(j + 1) * c].copy_from_slice(&ring.data[row * c..(row + 1) * c]);
                }
                conv.lin.apply(&self.taps, &mut self.tmp);
                relu_all(&mut self.tmp);
                std::mem::swap(&mut self.h, &mut self.tmp);
            }
            for (hv, rv) in self.h.iter_mut().zip(&self.res) {
                *hv = relu(*rv + *hv);
            }
        }
        self.steps += 1;
        w.neck.apply(&self.h, &mut self.neck);
        relu_all(&mut self.neck);
        let (hc, hr) = self.neck.split_at(w.n_cls);
        w.cls.apply(hc, &mut self.cls);
        w.reg.apply(hr, &mut self.reg);
        out[OUT_OP..OUT_DIR].copy_from_slice(&self.cls);
        let d = &self.reg[..3];
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-6);
        for (o, v) in out[OUT_DIR..OUT_MAG].iter_mut().zip(d) {
            *o = v / norm;
        }
        for (o, v) in out[OUT_MAG..OUT_LEN].iter_mut().zip(&self.reg[3..]) {
            *o = 1.0 / (1.0 + (-v).exp());
        }
    }
}

fn check_io(dim: usize, x: usize, out: usize) -> Result<()> {
    if x != dim {
        return Err(Error::Shape { what: "x".into(), expected: dim, got: x });
    }
    if out != OUT_LEN {
        return Err(Error::Shape { what: "out".into(), expected: OUT_LEN, got: out });
    }
    Ok(())
}
