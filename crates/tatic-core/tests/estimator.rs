//! Estimator and fit on torques synthesized from a known contact on the test arm.

#![allow(clippy::too_many_arguments, clippy::needless_range_loop)]

mod common;

use tatic_core::dynamics::{self, Data};
use tatic_core::estimator::{ContactEstimator, EstimatorConfig, Isolation, Observer, SampleTime, StepOutput};
use tatic_core::fit::{self, FitOptions, FitWorkspace};
use tatic_core::spatial::Vec3;
use tatic_core::urdf::model_from_urdf_str;

fn motion(n: usize, rows: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (mut q, mut qd, mut qdd) = (vec![0.0; rows * n], vec![0.0; rows * n], vec![0.0; rows * n]);
    for r in 0..rows {
        let t = r as f64 * 1e-3;
        for j in 0..n {
            let w = 1.0 + 0.4 * j as f64;
            q[r * n + j] = 0.3 + 0.2 * (w * t).sin();
            qd[r * n + j] = 0.2 * w * (w * t).cos();
            qdd[r * n + j] = -0.2 * w * w * (w * t).sin();
        }
    }
    (q, qd, qdd)
}

/// tau_meas = M qdd + h - J^T f on [on, off), per the crate's sign convention.
fn measured(
    model: &tatic_core::Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    link: usize,
    s: f64,
    f: Vec3,
    on: usize,
    off: usize,
) -> (Vec<f64>, Vec<f64>) {
    let n = model.dof();
    let rows = q.len() / n;
    let mut data = Data::new(model);
    let mut tau = vec![0.0; q.len()];
    let mut ext = vec![0.0; q.len()];
    let mut jac = vec![0.0; 3 * n];
    let point = model.contact[link].point(s);
    for r in 0..rows {
        let sl = r * n..(r + 1) * n;
        dynamics::rnea(
            model,
            &mut data,
            &q[sl.clone()],
            &qd[sl.clone()],
            &qdd[sl.clone()],
            &mut tau[sl.clone()],
        );
        if (on..off).contains(&r) {
            dynamics::point_jacobian_into(model, &data, link, &point, &mut jac);
            for j in 0..n {
                let e = jac[j] * f.x + jac[n + j] * f.y + jac[2 * n + j] * f.z;
                ext[r * n + j] = e;
                tau[r * n + j] -= e;
            }
        }
    }
    (tau, ext)
}

#[test]
fn noise_free_fit_recovers_s_and_f() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let (q, qd, qdd) = motion(n, 20);
    let f = Vec3::new(4.0, -7.0, 9.0);
    for (link, s) in [(3, 0.3), (4, 0.7), (5, 0.5)] {
        let (_, ext) = measured(&model, &q, &qd, &qdd, link, s, f, 0, 20);
        let mut data = Data::new(&model);
        let mut ws = FitWorkspace::new(&model);
        let opts = FitOptions { reg: 0.0, ..FitOptions::default() };
        let fit = fit::fit_contact_rows(&model, &mut data, &mut ws, link, &q, &ext, &opts).unwrap();
        assert!((fit.s - s).abs() < 1e-6, "link {link}: s {} vs {s}", fit.s);
        assert!((fit.f - f).norm() < 1e-6, "link {link}: f {:?}", fit.f);
    }
}

#[test]
fn step_equals_process_and_detects() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let rows = 1200;
    let (q, qd, qdd) = motion(n, rows);
    let (tau, _) = measured(&model, &q, &qd, &qdd, 4, 0.5, Vec3::new(10.0, 5.0, -8.0), 400, 900);
    for observer in [Observer::Residual, Observer::Momentum] {
        let mut cfg = EstimatorConfig::defaults(n);
        cfg.observer = observer;
        cfg.threshold = 0.5;
        cfg.tau_th = vec![0.05; n];
        let mut a = ContactEstimator::new(model.clone(), cfg.clone()).unwrap();
        let mut b = ContactEstimator::new(model.clone(), cfg).unwrap();
        let mut out_tau = vec![0.0; rows * n];
        let blank = StepOutput::EMPTY;
        let mut out = vec![blank; rows];
        a.process(&q, &qd, &tau, Some(&qdd), &mut out_tau, &mut out).unwrap();
        for r in 0..rows {
            let sl = r * n..(r + 1) * n;
            let o =
                b.step(&q[sl.clone()], &qd[sl.clone()], &tau[sl.clone()], Some(&qdd[sl.clone()])).unwrap();
            assert_eq!(o, out[r]);
            assert_eq!(b.tau_ext(), &out_tau[sl]);
        }
        assert!(!out[..400].iter().any(|o| o.contact), "{observer:?}: false alarm");
        assert!(out[500..900].iter().all(|o| o.contact && o.link == 4), "{observer:?}: missed");
        assert!(!out[1100..].iter().any(|o| o.contact), "{observer:?}: not cleared");
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let mut est = ContactEstimator::new(model.clone(), EstimatorConfig::defaults(n)).unwrap();
    assert!(est.step(&[0.0; 5], &[0.0; 6], &[0.0; 6], None).is_err());
    assert!(est.step(&[f64::NAN; 6], &[0.0; 6], &[0.0; 6], None).is_err());
    let mut data = Data::new(&model);
    let mut ws = FitWorkspace::new(&model);
    assert!(fit::fit_contact_rows(&model, &mut data, &mut ws, 2, &[], &[], &FitOptions::default()).is_err());
    assert!(fit::fit_contact_rows(
        &model,
        &mut data,
        &mut ws,
        9,
        &[0.0; 6],
        &[0.0; 6],
        &FitOptions::default()
    )
    .is_err());
    let mut cfg = EstimatorConfig::defaults(n);
    cfg.w_tau = vec![1.0; 2];
    assert!(ContactEstimator::new(model, cfg).is_err());
    assert!(model_from_urdf_str("<robot", None).is_err());
}

#[test]
fn block_equals_steps_and_posterior_finds_the_link_on_the_test_arm() {
    // ARM6 has a prismatic joint and an unaligned axis: both row kinds of the surface fit.
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let rows = 1200;
    let (q, qd, qdd) = motion(n, rows);
    let (tau, _) = measured(&model, &q, &qd, &qdd, 4, 0.5, Vec3::new(10.0, 5.0, -8.0), 300, 1100);
    let mut cfg = EstimatorConfig::defaults(n);
    cfg.isolation = Isolation::Posterior;
    // Costs here are in raw Nm^2 (W_tau = 1), where a per-joint penalty has no scale.
    cfg.surface.link_penalty = 0.0;
    cfg.threshold = 0.5;
    cfg.tau_th = vec![0.05; n];
    let mut a = ContactEstimator::new(model.clone(), cfg.clone()).unwrap();
    let mut b = ContactEstimator::new(model.clone(), cfg).unwrap();
    for start in (0..rows).step_by(20) {
        let sl = start * n..(start + 20) * n;
        let blk =
            b.step_block(&q[sl.clone()], &qd[sl.clone()], &tau[sl.clone()], Some(&qdd[sl]), None).unwrap();
        let mut last = StepOutput::EMPTY;
        let mut any_new = false;
        for r in start..start + 20 {
            let s = r * n..(r + 1) * n;
            last = a.step(&q[s.clone()], &qd[s.clone()], &tau[s.clone()], Some(&qdd[s])).unwrap();
            any_new |= last.fit_new;
        }
        assert_eq!(blk.last.link, last.link);
        assert_eq!(blk.last.fit_new, any_new);
        assert_eq!(a.posterior(), b.posterior());
        assert_eq!(a.estimate(), b.estimate());
        if start + 20 == 1080 {
            // Which link wins on this short-armed test robot is a matter of grid resolution
            // (links 3-5 fit within a few Nm^2); the Panda's accuracy is tested from Python.
            let e = a.estimate().expect("an estimate late in the contact");
            assert!((a.posterior().iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(e.link >= 3 && a.evidence()[0] > 100.0 * a.evidence()[4]);
        }
    }
}

#[test]
fn timestamps_gaps_and_order() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let (q, qd, _) = motion(n, 10);
    let tau = vec![0.0; n];
    let mut est = ContactEstimator::new(model, EstimatorConfig::defaults(n)).unwrap();
    let o = est.step_at(&q[..n], &qd[..n], &tau, None, SampleTime::At(1.0)).unwrap();
    assert!(!o.gap);
    let o = est.step_at(&q[n..2 * n], &qd[n..2 * n], &tau, None, SampleTime::At(1.0015)).unwrap();
    assert!(!o.gap && (o.dt - 0.0015).abs() < 1e-12);
    let o = est.step_at(&q[2 * n..3 * n], &qd[2 * n..3 * n], &tau, None, SampleTime::At(1.5)).unwrap();
    assert!(o.gap && !o.contact);
    assert!(est.step_at(&q[..n], &qd[..n], &tau, None, SampleTime::At(1.5)).is_err());
    assert!(est.step_at(&q[..n], &qd[..n], &tau, None, SampleTime::Dt(-1.0)).is_err());
}

/// Buffers are sized from the config (bias history by bias_delay / dt, rings by window, the
/// fit grid, the surface grid): out-of-range values are a config error, never an unbounded
/// or overflowing allocation. `dt = 5e-324` once panicked with "capacity overflow" (found by
/// tests/test_fuzz.py; corpus in tests/data/fuzz_corpus/estimator_config.jsonl).
#[test]
fn config_bounds_keep_every_buffer_finite() {
    let n = 7;
    let cases: Vec<(&str, Box<dyn Fn(&mut EstimatorConfig)>)> = vec![
        ("dt", Box::new(|c| c.dt = 5e-324)),
        ("dt", Box::new(|c| c.dt = 1e-9)),
        ("dt", Box::new(|c| c.dt = 2.0)),
        ("window", Box::new(|c| c.window = usize::MAX)),
        ("window", Box::new(|c| c.window = 100_001)),
        ("grid", Box::new(|c| c.fit.grid = usize::MAX)),
        ("surface_grid", Box::new(|c| c.surface.n_s = 1_000_000)),
        ("surface_grid", Box::new(|c| c.surface.n_phi = usize::MAX)),
    ];
    for (what, set) in cases {
        let mut c = EstimatorConfig::defaults(n);
        set(&mut c);
        let err = c.validate(n).expect_err(what).to_string();
        assert!(err.contains(what), "{what}: {err}");
    }
    let mut c = EstimatorConfig::defaults(n);
    c.dt = 1e-5;
    c.window = 100_000;
    assert!(c.validate(n).is_ok());
}

/// A push ramped up over `ramp` samples from `on`, held to `off`.
fn ramped(
    model: &tatic_core::Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    f: Vec3,
    on: usize,
    ramp: usize,
    off: usize,
) -> (Vec<f64>, Vec<f64>) {
    let n = model.dof();
    let (tau0, _) = measured(model, q, qd, qdd, 4, 0.5, Vec3::zeros(), 0, 0);
    let (tau1, ext1) = measured(model, q, qd, qdd, 4, 0.5, f, on, off);
    let (mut tau, mut ext) = (tau0.clone(), vec![0.0; q.len()]);
    for r in on..off {
        let a = ((r - on + 1) as f64 / ramp as f64).min(1.0);
        for j in 0..n {
            let i = r * n + j;
            tau[i] = tau0[i] + a * (tau1[i] - tau0[i]);
            ext[i] = a * ext1[i];
        }
    }
    (tau, ext)
}

#[test]
fn rise_is_the_time_since_the_residual_crossed_its_fraction_and_longer_for_gradual_pushes() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let rows = 1500;
    let (q, qd, qdd) = motion(n, rows);
    let mut cfg = EstimatorConfig::defaults(n);
    cfg.threshold = 0.5;
    cfg.tau_th = vec![0.05; n];
    let mut rises = Vec::new();
    for ramp in [5usize, 150, 400] {
        let (tau, ext) = ramped(&model, &q, &qd, &qdd, Vec3::new(10.0, 5.0, -8.0), 400, ramp, 1100);
        let mut est = ContactEstimator::new(model.clone(), cfg.clone()).unwrap();
        let mut out_tau = vec![0.0; rows * n];
        let mut out = vec![StepOutput::EMPTY; rows];
        est.process(&q, &qd, &tau, Some(&qdd), &mut out_tau, &mut out).unwrap();
        let det = out.iter().position(|o| o.contact).expect("the push is detected");
        assert!(out[..det].iter().all(|o| o.rise == 0.0));
        // With the exact acceleration the residual is the external torque itself: the rise is
        // known in closed form from it.
        let norm = |r: usize| (0..n).map(|j| ext[r * n + j].powi(2)).sum::<f64>().sqrt();
        let level = cfg.rise_fraction * norm(det);
        let below = (0..det).rev().find(|&r| norm(r) < level).unwrap();
        let want = (det - below) as f64 * cfg.dt;
        let rise = out[det].rise;
        assert!((rise - want).abs() < 1e-12, "ramp {ramp}: rise {rise} vs {want}");
        let last = out.iter().rposition(|o| o.contact).unwrap();
        assert!(out[det..=last].iter().all(|o| o.rise == rise), "held through the contact");
        assert!(out[last + 1..].iter().all(|o| o.rise == 0.0));
        rises.push(rise);
    }
    assert!(rises[0] < rises[1] && rises[1] < rises[2], "gradual pushes rise longer: {rises:?}");
}

#[test]
fn rise_config_is_checked() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    for (frac, horizon) in [(0.0, 1.0), (1.0, 1.0), (0.3, 0.0), (0.3, 20.0), (f64::NAN, 1.0)] {
        let mut cfg = EstimatorConfig::defaults(n);
        cfg.rise_fraction = frac;
        cfg.rise_horizon = horizon;
        assert!(ContactEstimator::new(model.clone(), cfg).is_err(), "{frac} {horizon}");
    }
}
