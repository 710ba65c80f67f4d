//! Internal consistency of the dynamics algorithms (the equality with Pinocchio is tested from
//! Python, where `pin` is available).

mod common;

use nalgebra::{DMatrix, DVector};
use tatic_core::dynamics::{self, Data};
use tatic_core::urdf::model_from_urdf_str;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn state(n: usize, seed: &mut u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let q = (0..n).map(|_| lcg(seed) * 2.0).collect();
    let qd = (0..n).map(|_| lcg(seed) * 1.5).collect();
    let qdd = (0..n).map(|_| lcg(seed) * 3.0).collect();
    (q, qd, qdd)
}

#[test]
fn side_branch_is_locked_and_chain_found() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    // The side branch has one movable joint; the longest chain (j1..j6) must win.
    assert_eq!(model.joint_names(), vec!["j1", "j2", "j3", "j4", "j5", "j6"]);
    assert_eq!(model.link_names()[3], "l4");
    assert!(model.frame("tool").unwrap().body == Some(5));
    assert!(model.frame("side").unwrap().body == Some(3));
}

#[test]
fn rnea_equals_crba_plus_nle() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let mut data = Data::new(&model);
    let mut seed = 7;
    for _ in 0..20 {
        let (q, qd, qdd) = state(n, &mut seed);
        let mut tau = vec![0.0; n];
        let mut nle = vec![0.0; n];
        dynamics::rnea(&model, &mut data, &q, &qd, &qdd, &mut tau);
        dynamics::nonlinear_effects(&model, &mut data, &q, &qd, &mut nle);
        dynamics::crba(&model, &mut data, &q);
        let m = data.mass_matrix.clone();
        let pred = &m * DVector::from_column_slice(&qdd) + DVector::from_column_slice(&nle);
        for i in 0..n {
            assert!((pred[i] - tau[i]).abs() < 1e-10 * (1.0 + tau[i].abs()));
        }
        // Symmetric positive definite.
        assert!((m.clone() - m.transpose()).abs().max() < 1e-14);
        assert!(m.cholesky().is_some());
    }
}

#[test]
fn coriolis_matrix_properties() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let mut data = Data::new(&model);
    let mut seed = 11;
    for _ in 0..10 {
        let (q, qd, _) = state(n, &mut seed);
        let mut c = DMatrix::zeros(n, n);
        dynamics::coriolis_matrix(&model, &mut data, &q, &qd, &mut c);
        let mut nle = vec![0.0; n];
        let mut g = vec![0.0; n];
        dynamics::nonlinear_effects(&model, &mut data, &q, &qd, &mut nle);
        dynamics::gravity_torque(&model, &mut data, &q, &mut g);
        let cqd = &c * DVector::from_column_slice(&qd);
        for i in 0..n {
            assert!((cqd[i] - (nle[i] - g[i])).abs() < 1e-10, "C qd != nle - g");
        }
        // Mdot = C + C^T, Mdot by central differences along qd.
        let h = 1e-6;
        let qp: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + h * b).collect();
        let qm: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a - h * b).collect();
        dynamics::crba(&model, &mut data, &qp);
        let mp = data.mass_matrix.clone();
        dynamics::crba(&model, &mut data, &qm);
        let mdot = (mp - data.mass_matrix.clone()) / (2.0 * h);
        assert!((mdot - (&c + c.transpose())).abs().max() < 1e-6);
        let mut ctq = vec![0.0; n];
        dynamics::coriolis_transpose_times_velocity(&model, &mut data, &q, &qd, &mut ctq);
        let want = c.transpose() * DVector::from_column_slice(&qd);
        for i in 0..n {
            assert!((ctq[i] - want[i]).abs() < 1e-10, "C^T qd mismatch at {i}: {} vs {}", ctq[i], want[i]);
        }
    }
}

#[test]
fn momentum_terms_match_crba_gravity_and_coriolis() {
    let model = model_from_urdf_str(common::ARM6, None).unwrap();
    let n = model.dof();
    let mut data = Data::new(&model);
    let mut seed = 21;
    for _ in 0..10 {
        let (q, qd, _) = state(n, &mut seed);
        let (mut p, mut beta, mut g, mut ctq) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        dynamics::momentum_terms(&model, &mut data, &q, &qd, &mut p, &mut beta);
        dynamics::crba(&model, &mut data, &q);
        let want_p = &data.mass_matrix * DVector::from_column_slice(&qd);
        dynamics::gravity_torque(&model, &mut data, &q, &mut g);
        dynamics::coriolis_transpose_times_velocity(&model, &mut data, &q, &qd, &mut ctq);
        for i in 0..n {
            assert!((p[i] - want_p[i]).abs() < 1e-10);
            assert!((beta[i] - (g[i] - ctq[i])).abs() < 1e-10);
        }
    }
}
