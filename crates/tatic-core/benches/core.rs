//! Hot-path timings of tatic-core on the shipped Panda. Targets (issue #2): estimator step
//! <= 1 us, process >= 1 M samples/s, fit over a 20-sample window <= 30 us.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::DMatrix;
use tatic_core::dynamics::{self, Data};
use tatic_core::estimator::{ContactEstimator, EstimatorConfig, Isolation, Observer, StepOutput};
use tatic_core::fit::{self, FitOptions, FitWorkspace, IsolationCriterion};
use tatic_core::{robot_file, urdf, Model};

fn panda() -> Model {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../python/tatic/models/robots/panda");
    let mut m = urdf::model_from_urdf_file(&dir.join("panda.urdf"), None).expect("panda.urdf");
    robot_file::apply_file(&mut m, &dir.join("panda.tatic.json")).expect("panda.tatic.json");
    m
}

fn signals(n: usize, rows: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut q = vec![0.0; rows * n];
    let mut qd = vec![0.0; rows * n];
    let mut tau = vec![0.0; rows * n];
    for r in 0..rows {
        let t = r as f64 * 1e-3;
        for j in 0..n {
            let w = 1.0 + 0.3 * j as f64;
            q[r * n + j] = 0.3 * (w * t).sin() + 0.1 * j as f64;
            qd[r * n + j] = 0.3 * w * (w * t).cos();
            tau[r * n + j] = 0.5 * (j as f64 - 3.0);
        }
    }
    (q, qd, tau)
}

fn dynamics_benches(c: &mut Criterion) {
    let model = panda();
    let n = model.dof();
    let mut data = Data::new(&model);
    let (q, qd, _) = signals(n, 1);
    let qdd = vec![0.4; n];
    let mut tau = vec![0.0; n];
    let mut cm = DMatrix::zeros(n, n);
    c.bench_function("rnea", |b| {
        b.iter(|| dynamics::rnea(&model, &mut data, black_box(&q), &qd, &qdd, &mut tau))
    });
    c.bench_function("crba", |b| b.iter(|| dynamics::crba(&model, &mut data, black_box(&q))));
    c.bench_function("coriolis_matrix", |b| {
        b.iter(|| dynamics::coriolis_matrix(&model, &mut data, black_box(&q), &qd, &mut cm))
    });
}

fn estimator_benches(c: &mut Criterion) {
    let model = panda();
    let n = model.dof();
    let rows = 10_000;
    let (q, qd, tau) = signals(n, rows);
    for (name, observer) in [("residual", Observer::Residual), ("momentum", Observer::Momentum)] {
        let mut cfg = EstimatorConfig::defaults(n);
        cfg.observer = observer;
        let mut est = ContactEstimator::new(model.clone(), cfg.clone()).expect("config");
        let mut k = 0;
        c.bench_function(&format!("estimator_step_{name}"), |b| {
            b.iter(|| {
                let s = (k % rows) * n;
                k += 1;
                black_box(est.step(&q[s..s + n], &qd[s..s + n], &tau[s..s + n], None).expect("step"))
            })
        });
        let mut group = c.benchmark_group(format!("process_{name}"));
        group.throughput(Throughput::Elements(rows as u64));
        let mut out_tau = vec![0.0; rows * n];
        let blank = StepOutput::EMPTY;
        let mut out = vec![blank; rows];
        group.bench_function("10k_samples", |b| {
            b.iter(|| {
                est.reset();
                est.process(&q, &qd, &tau, None, &mut out_tau, &mut out).expect("process")
            })
        });
        group.finish();
    }
}

/// One semantic step (a 20-sample block) from the streaming API: free motion, and in contact
/// with every per-window computation (Eq. 5, fit rule over 7 links, the paper's fit, surface
/// evidence and posterior). Every in-contact block contains exactly one window end.
fn block_benches(c: &mut Criterion) {
    let model = panda();
    let n = model.dof();
    let rows = 10_000;
    let (q, qd, tau) = signals(n, rows);
    for (name, contact) in [("free", false), ("contact_posterior", true)] {
        let mut cfg = EstimatorConfig::defaults(n);
        cfg.observer = Observer::Momentum;
        cfg.isolation = Isolation::Posterior;
        cfg.threshold = if contact { 1e-12 } else { 1e12 };
        cfg.n_on = 1;
        let mut est = ContactEstimator::new(model.clone(), cfg).expect("config");
        let mut k = 0;
        c.bench_function(&format!("step_block_20_{name}"), |b| {
            b.iter(|| {
                let s = (k % (rows / 20)) * 20 * n;
                k += 1;
                let o =
                    est.step_block(&q[s..s + 20 * n], &qd[s..s + 20 * n], &tau[s..s + 20 * n], None, None);
                black_box(o.expect("block"))
            })
        });
    }
}

fn fit_benches(c: &mut Criterion) {
    let model = panda();
    let n = model.dof();
    let mut data = Data::new(&model);
    let mut ws = FitWorkspace::new(&model);
    let (q, _, tau) = signals(n, 20);
    let opts = FitOptions::default();
    c.bench_function("fit_contact_20", |b| {
        b.iter(|| {
            fit::fit_contact_rows(&model, &mut data, &mut ws, 5, black_box(&q), &tau, &opts).expect("fit")
        })
    });
    let mut costs = vec![0.0; n];
    c.bench_function("isolate_contact_20_from_link1", |b| {
        b.iter(|| {
            fit::isolate_contact_rows(
                &model,
                &mut data,
                &mut ws,
                0,
                black_box(&q),
                &tau,
                &opts,
                &IsolationCriterion::default(),
                &mut costs,
            )
            .expect("isolate")
        })
    });
}

criterion_group!(benches, dynamics_benches, estimator_benches, block_benches, fit_benches);
criterion_main!(benches);
