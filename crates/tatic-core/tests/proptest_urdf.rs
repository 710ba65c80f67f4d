//! Property-based tests of the URDF loader (proptest, shrinking to a minimal failing chain):
//! generated serial chains whose every number, axis, joint type and name is drawn from
//! ranges that include the absurd (NaN, ±inf, 1e308, negative masses, zero axes, unknown
//! types, duplicate names). Properties:
//! - any generated file gives a model or an `Err`, never a panic;
//! - a chain of sane numbers always loads, with one degree of freedom per movable joint, and
//!   its inverse dynamics are finite at any finite state within the joint range;
//! - a model that loads never holds a non-finite or negative inertial (the loader refuses
//!   them, so the estimator never sees one).
//! `PROPTEST_CASES=N` runs N cases per property instead of the CI default (docs/reliability.md).

use proptest::prelude::*;

use tatic_core::dynamics::{self, Data};
use tatic_core::urdf::model_from_urdf_str;

fn num_wild() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (-2.0f64..2.0).prop_map(|x| format!("{x}")),
        1 => Just("nan".to_string()),
        1 => Just("inf".to_string()),
        1 => Just("-inf".to_string()),
        1 => Just("1e308".to_string()),
        1 => Just("-1e-320".to_string()),
        1 => Just("".to_string()),
        1 => Just("x".to_string()),
    ]
}

#[derive(Clone, Debug)]
struct Joint {
    kind: String,
    xyz: [String; 3],
    rpy: [String; 3],
    axis: [String; 3],
    limits: [String; 2],
    mass: String,
    com: [String; 3],
    inertia: [String; 6],
    name: String,
}

fn joint(wild: bool) -> impl Strategy<Value = Joint> {
    let n = move |lo: f64, hi: f64| -> BoxedStrategy<String> {
        if wild { num_wild().boxed() } else { (lo..hi).prop_map(|x| format!("{x}")).boxed() }
    };
    let kind: BoxedStrategy<String> = if wild {
        prop_oneof![Just("revolute"), Just("continuous"), Just("prismatic"), Just("fixed"),
                    Just("floating"), Just("planar"), Just("hinge")]
            .prop_map(str::to_string).boxed()
    } else {
        prop_oneof![Just("revolute"), Just("continuous"), Just("prismatic"), Just("fixed")]
            .prop_map(str::to_string).boxed()
    };
    let axis: BoxedStrategy<[String; 3]> = if wild {
        [n(-1.0, 1.0), n(-1.0, 1.0), n(-1.0, 1.0)].boxed()
    } else {
        // a unit axis direction (never zero): one of the frame's axes, either sign, tilted
        (0usize..3, prop::bool::ANY, -0.3f64..0.3).prop_map(|(k, neg, t)| {
            let mut a = [t, t, t];
            a[k] = if neg { -1.0 } else { 1.0 };
            a.map(|x| format!("{x}"))
        }).boxed()
    };
    let name: BoxedStrategy<String> = if wild {
        prop_oneof![Just("j".to_string()), "[a-z]{1,3}"].boxed()
    } else {
        Just(String::new()).boxed()
    };
    (
        kind,
        [n(-0.3, 0.3), n(-0.3, 0.3), n(-0.3, 0.3)],
        [n(-3.2, 3.2), n(-3.2, 3.2), n(-3.2, 3.2)],
        axis,
        [n(-3.0, -0.1), n(0.1, 3.0)],
        n(0.1, 5.0),
        [n(-0.1, 0.1), n(-0.1, 0.1), n(-0.1, 0.1)],
        // a diagonal-dominant inertia (ixx, iyy, izz large, products small): positive definite
        [n(0.01, 0.1), n(-0.001, 0.001), n(-0.001, 0.001), n(0.01, 0.1), n(-0.001, 0.001), n(0.01, 0.1)],
        name,
    )
        .prop_map(|(kind, xyz, rpy, axis, limits, mass, com, inertia, name)| Joint {
            kind, xyz, rpy, axis, limits, mass, com, inertia, name,
        })
}

fn urdf(joints: &[Joint]) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<robot name=\"gen\">\n  <link name=\"l0\"/>\n");
    for (i, j) in joints.iter().enumerate() {
        let c = i + 1;
        let [ixx, ixy, ixz, iyy, iyz, izz] = &j.inertia;
        s += &format!(
            "  <link name=\"l{c}\"><inertial><origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/>\
             <mass value=\"{}\"/><inertia ixx=\"{ixx}\" ixy=\"{ixy}\" ixz=\"{ixz}\" iyy=\"{iyy}\" \
             iyz=\"{iyz}\" izz=\"{izz}\"/></inertial></link>\n",
            j.com[0], j.com[1], j.com[2], j.mass
        );
        s += &format!(
            "  <joint name=\"j{c}{}\" type=\"{}\"><parent link=\"l{i}\"/><child link=\"l{c}\"/>\
             <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/><axis xyz=\"{} {} {}\"/>\
             <limit lower=\"{}\" upper=\"{}\" effort=\"80\" velocity=\"2\"/></joint>\n",
            j.name, j.kind, j.xyz[0], j.xyz[1], j.xyz[2], j.rpy[0], j.rpy[1], j.rpy[2],
            j.axis[0], j.axis[1], j.axis[2], j.limits[0], j.limits[1]
        );
    }
    s + "</robot>\n"
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(256),
        ..ProptestConfig::default()
    })]

    #[test]
    fn any_generated_chain_loads_or_errs_and_never_panics(
        joints in prop::collection::vec(joint(true), 0..9),
    ) {
        let text = urdf(&joints);
        if let Ok(model) = model_from_urdf_str(&text, None) {
            // What loads is sane enough for the estimator: finite inertials, non-negative mass.
            for b in &model.bodies {
                let i = &b.inertia;
                prop_assert!(i.mass.is_finite() && i.mass >= 0.0, "mass {} loaded from\n{text}", i.mass);
                prop_assert!(i.mc.iter().chain(i.io.iter()).all(|x| x.is_finite()),
                             "a non-finite inertial loaded from\n{text}");
                prop_assert!(b.axis.iter().all(|x| x.is_finite()) && (b.axis.norm() - 1.0).abs() < 1e-9,
                             "axis {:?} loaded from\n{text}", b.axis);
            }
            let n = model.dof();
            let mut data = Data::new(&model);
            let z = vec![0.0; n];
            let mut tau = vec![0.0; n];
            dynamics::rnea(&model, &mut data, &z, &z, &z, &mut tau);
        }
    }

    #[test]
    fn a_sane_chain_always_loads_and_its_dynamics_are_finite(
        joints in prop::collection::vec(joint(false), 1..9),
        state in prop::collection::vec((-1.0f64..1.0, -2.0f64..2.0, -5.0f64..5.0), 8),
    ) {
        let text = urdf(&joints);
        let movable = joints.iter().filter(|j| j.kind != "fixed").count();
        let model = model_from_urdf_str(&text, None);
        if movable == 0 {
            prop_assert!(model.is_err(), "a chain of fixed joints has no degree of freedom");
            return Ok(());
        }
        let model = model.map_err(|e| TestCaseError::fail(format!("{e} for\n{text}")))?;
        prop_assert_eq!(model.dof(), movable);
        let n = model.dof();
        let q: Vec<f64> = state.iter().take(n).map(|s| s.0).collect();
        let v: Vec<f64> = state.iter().take(n).map(|s| s.1).collect();
        let a: Vec<f64> = state.iter().take(n).map(|s| s.2).collect();
        let mut data = Data::new(&model);
        let mut tau = vec![0.0; n];
        dynamics::rnea(&model, &mut data, &q, &v, &a, &mut tau);
        prop_assert!(tau.iter().all(|t| t.is_finite()), "tau {tau:?} for\n{text}");
    }
}
