//! The estimator's config dict: every key has a default, so `{}` is valid, and an unknown key
//! is an error rather than a silently ignored typo.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};
use tatic_core::estimator::{EstimatorConfig, Isolation, IsolationStart, Observer};
use tatic_core::model::Friction;

use crate::convert::value_error;

pub const KEYS: &[&str] = &[
    "observer",
    "dt",
    "qdd_cutoff_hz",
    "momentum_gain",
    "friction",
    "W_tau",
    "ewma_alpha",
    "threshold",
    "N_on",
    "N_off",
    "tau_th",
    "window",
    "F_max",
    "reg",
    "grid",
    "isolation",
    "isolation_weighted",
    "isolation_margin",
    "isolation_min_gain",
    "isolation_start",
    "max_gap",
    "bias_time",
    "bias_delay",
    "cone_angle_deg",
    "pull_penalty",
    "link_penalty",
    "posterior_forget",
    "posterior_temperature",
    "surface_grid",
    "settle_prob",
    "settle_windows",
    "fit_rule",
    "posterior_weights",
    "bias_detect",
    "rise_fraction",
    "rise_horizon",
];

/// The value as Python writes it, for error messages.
fn shown(v: &Bound<'_, PyAny>) -> String {
    v.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".into())
}

/// A scalar broadcast to n values, or a list of n values.
fn per_joint(v: &Bound<'_, PyAny>, key: &str, n: usize) -> PyResult<Vec<f64>> {
    if let Ok(x) = v.extract::<f64>() {
        return Ok(vec![x; n]);
    }
    let xs: Vec<f64> = v.extract().map_err(|_| {
        value_error(format!("config '{key}': expected a number or {n} numbers, got {}", shown(v)))
    })?;
    if xs.len() != n {
        return Err(value_error(format!("config '{key}': expected {n} values, got {}", xs.len())));
    }
    Ok(xs)
}

fn number(v: &Bound<'_, PyAny>, key: &str) -> PyResult<f64> {
    if v.is_instance_of::<pyo3::types::PyBool>() {
        return Err(value_error(format!("config '{key}': expected a number, got {}", shown(v))));
    }
    v.extract().map_err(|_| value_error(format!("config '{key}': expected a number, got {}", shown(v))))
}

fn count(v: &Bound<'_, PyAny>, key: &str) -> PyResult<usize> {
    if v.is_instance_of::<pyo3::types::PyBool>() {
        return Err(value_error(format!(
            "config '{key}': expected a non-negative integer, got {}",
            shown(v)
        )));
    }
    v.extract().map_err(|_| {
        value_error(format!("config '{key}': expected a non-negative integer, got {}", shown(v)))
    })
}

fn string(v: &Bound<'_, PyAny>, key: &str) -> PyResult<String> {
    v.extract().map_err(|_| value_error(format!("config '{key}': expected a string, got {}", shown(v))))
}

pub fn parse(config: Option<&Bound<'_, PyDict>>, n: usize) -> PyResult<EstimatorConfig> {
    let mut c = EstimatorConfig::defaults(n);
    let Some(d) = config else { return Ok(c) };
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| value_error("config keys must be strings"))?;
        match key.as_str() {
            "observer" => {
                let s = string(&v, &key)?;
                c.observer = match s.as_str() {
                    "residual" => Observer::Residual,
                    "momentum" => Observer::Momentum,
                    _ => {
                        return Err(value_error(format!(
                            "config 'observer': '{s}' is not 'residual' or 'momentum'"
                        )))
                    }
                };
            }
            "dt" => c.dt = number(&v, &key)?,
            "qdd_cutoff_hz" => c.qdd_cutoff_hz = number(&v, &key)?,
            "momentum_gain" => c.momentum_gain = per_joint(&v, &key, n)?,
            "friction" => {
                c.friction = if v.is_none() {
                    None
                } else {
                    let fd = v.cast::<PyDict>().map_err(|_| {
                        value_error(format!("config 'friction': expected a dict or None, got {}", shown(&v)))
                    })?;
                    let get = |name: &str| -> PyResult<Bound<'_, PyAny>> {
                        fd.get_item(name)?
                            .ok_or_else(|| value_error(format!("config 'friction': missing '{name}'")))
                    };
                    let cv = match fd.get_item("coulomb_velocity")? {
                        Some(x) => number(&x, "friction.coulomb_velocity")?,
                        None => 0.02,
                    };
                    Some(Friction {
                        viscous: per_joint(&get("viscous")?, "friction.viscous", n)?,
                        coulomb: per_joint(&get("coulomb")?, "friction.coulomb", n)?,
                        coulomb_velocity: cv,
                    })
                };
            }
            "W_tau" => c.w_tau = per_joint(&v, &key, n)?,
            "ewma_alpha" => c.ewma_alpha = number(&v, &key)?,
            "threshold" => c.threshold = number(&v, &key)?,
            "N_on" => c.n_on = count(&v, &key)?,
            "N_off" => c.n_off = count(&v, &key)?,
            "tau_th" => c.tau_th = per_joint(&v, &key, n)?,
            "window" => c.window = count(&v, &key)?,
            "F_max" => c.fit.f_max = number(&v, &key)?,
            "reg" => c.fit.reg = number(&v, &key)?,
            "grid" => c.fit.grid = count(&v, &key)?,
            "isolation" => {
                let s = string(&v, &key)?;
                c.isolation = match s.as_str() {
                    "threshold" => Isolation::Threshold,
                    "fit" => Isolation::Fit,
                    "posterior" => Isolation::Posterior,
                    _ => {
                        return Err(value_error(format!(
                            "config 'isolation': '{s}' is not 'threshold', 'fit' or 'posterior'"
                        )))
                    }
                };
            }
            "isolation_margin" => c.criterion.margin = number(&v, &key)?,
            "isolation_min_gain" => c.criterion.min_gain = number(&v, &key)?,
            "isolation_weighted" => {
                c.isolation_weighted = v.extract().map_err(|_| {
                    value_error(format!(
                        "config 'isolation_weighted': expected true or false, got {}",
                        shown(&v)
                    ))
                })?
            }
            "isolation_start" => {
                let s = string(&v, &key)?;
                c.isolation_start = match s.as_str() {
                    "sample" => IsolationStart::Sample,
                    "window" => IsolationStart::Window,
                    "base" => IsolationStart::Base,
                    _ => {
                        return Err(value_error(format!(
                            "config 'isolation_start': '{s}' is not 'sample', 'window' or 'base'"
                        )))
                    }
                };
            }
            "max_gap" => c.max_gap = number(&v, &key)?,
            "bias_time" => c.bias_time = number(&v, &key)?,
            "bias_delay" => c.bias_delay = number(&v, &key)?,
            "cone_angle_deg" => c.surface.cone_angle = number(&v, &key)?.to_radians(),
            "pull_penalty" => c.surface.pull_penalty = number(&v, &key)?,
            "link_penalty" => c.surface.link_penalty = number(&v, &key)?,
            "posterior_forget" => c.surface.forget = number(&v, &key)?,
            "posterior_temperature" => c.surface.temperature = number(&v, &key)?,
            "surface_grid" => {
                let g: Vec<usize> = v.extract().map_err(|_| {
                    value_error(format!(
                        "config 'surface_grid': expected [n_along, n_around], got {}",
                        shown(&v)
                    ))
                })?;
                let [ns, nphi] = g[..] else {
                    return Err(value_error(format!(
                        "config 'surface_grid': expected [n_along, n_around], got {}",
                        shown(&v)
                    )));
                };
                c.surface.n_s = ns;
                c.surface.n_phi = nphi;
            }
            "settle_prob" => c.settle_prob = number(&v, &key)?,
            "rise_fraction" => c.rise_fraction = number(&v, &key)?,
            "rise_horizon" => c.rise_horizon = number(&v, &key)?,
            "settle_windows" => c.settle_windows = count(&v, &key)?,
            "bias_detect" => {
                c.bias_detect = v.extract().map_err(|_| {
                    value_error(format!("config 'bias_detect': expected true or false, got {}", shown(&v)))
                })?
            }
            "fit_rule" => {
                c.fit_rule = v.extract().map_err(|_| {
                    value_error(format!("config 'fit_rule': expected true or false, got {}", shown(&v)))
                })?
            }
            "posterior_weights" => {
                c.posterior_weights = if v.is_none() { None } else { Some(per_joint(&v, &key, n)?) }
            }
            _ => {
                return Err(value_error(format!("config: unknown key '{key}' (known: {})", KEYS.join(", "))));
            }
        }
    }
    Ok(c)
}

pub fn to_dict<'py>(
    py: Python<'py>,
    c: &EstimatorConfig,
    robot_friction: &Friction,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "observer",
        match c.observer {
            Observer::Residual => "residual",
            Observer::Momentum => "momentum",
        },
    )?;
    d.set_item("dt", c.dt)?;
    d.set_item("qdd_cutoff_hz", c.qdd_cutoff_hz)?;
    d.set_item("momentum_gain", c.momentum_gain.clone())?;
    let f = c.friction.as_ref().unwrap_or(robot_friction);
    let fd = PyDict::new(py);
    fd.set_item("viscous", f.viscous.clone())?;
    fd.set_item("coulomb", f.coulomb.clone())?;
    fd.set_item("coulomb_velocity", f.coulomb_velocity)?;
    d.set_item("friction", fd)?;
    d.set_item("W_tau", c.w_tau.clone())?;
    d.set_item("ewma_alpha", c.ewma_alpha)?;
    d.set_item("threshold", c.threshold)?;
    d.set_item("N_on", c.n_on)?;
    d.set_item("N_off", c.n_off)?;
    d.set_item("tau_th", c.tau_th.clone())?;
    d.set_item("window", c.window)?;
    d.set_item("F_max", c.fit.f_max)?;
    d.set_item("reg", c.fit.reg)?;
    d.set_item("grid", c.fit.grid)?;
    d.set_item(
        "isolation",
        match c.isolation {
            Isolation::Threshold => "threshold",
            Isolation::Fit => "fit",
            Isolation::Posterior => "posterior",
        },
    )?;
    d.set_item("isolation_weighted", c.isolation_weighted)?;
    d.set_item("isolation_margin", c.criterion.margin)?;
    d.set_item("isolation_min_gain", c.criterion.min_gain)?;
    d.set_item(
        "isolation_start",
        match c.isolation_start {
            IsolationStart::Sample => "sample",
            IsolationStart::Window => "window",
            IsolationStart::Base => "base",
        },
    )?;
    d.set_item("max_gap", c.max_gap)?;
    d.set_item("bias_time", c.bias_time)?;
    d.set_item("bias_delay", c.bias_delay)?;
    d.set_item("cone_angle_deg", c.surface.cone_angle.to_degrees())?;
    d.set_item("pull_penalty", c.surface.pull_penalty)?;
    d.set_item("link_penalty", c.surface.link_penalty)?;
    d.set_item("posterior_forget", c.surface.forget)?;
    d.set_item("posterior_temperature", c.surface.temperature)?;
    d.set_item("surface_grid", vec![c.surface.n_s, c.surface.n_phi])?;
    d.set_item("settle_prob", c.settle_prob)?;
    d.set_item("settle_windows", c.settle_windows)?;
    d.set_item("fit_rule", c.fit_rule)?;
    d.set_item("bias_detect", c.bias_detect)?;
    d.set_item("posterior_weights", c.posterior_weights.clone())?;
    d.set_item("rise_fraction", c.rise_fraction)?;
    d.set_item("rise_horizon", c.rise_horizon)?;
    Ok(d)
}
