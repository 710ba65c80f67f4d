"""The five feature blocks of Eq. 17, vectorised over any leading shape.

One implementation of the math serves both drivers: the online path calls it with one step
((3,) vectors), the offline path with a whole episode ((T, 3) arrays). Everything is a
function of estimated quantities (tatic_core's detection, isolation and force fit) and the
task context; nothing here reads ground truth.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tatic.features.canonical import project
from tatic.features.spec import FeatureSpec

Array = NDArray[np.float64]


def _unit(v: Array, min_norm: float) -> tuple[Array, Array]:
    n = np.linalg.norm(v, axis=-1)
    ok = n > min_norm
    u = np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], 0.0)
    return u, n


def _cos(a: Array, b: Array) -> Array:
    return np.sum(a * b, axis=-1)


def posterior_or_zeros(posterior: Array | None, n_links: int) -> Array:
    """The estimator's link posterior as a (n_links,) float array; zeros when it has none."""
    if posterior is None:
        return np.zeros(n_links)
    p = np.asarray(posterior, dtype=float).reshape(-1)
    if p.size != n_links:
        raise ValueError(f"link posterior has {p.size} entries, the feature spec {n_links}")
    return p


def compute(spec: FeatureSpec, E: Array, v_ref: Array, p_ee: Array, force: Array,
            point: Array, link: NDArray[np.int64], s: Array, q_bit: Array,
            hw_centre: Array, hw_radius: float, goals: Array,
            posterior: Array | None = None, rise: Array | None = None) -> Array:
    """All features of `spec.representation` (spec.all_names order), shape (..., D_all).

    E (...,3,3) canonical frame; v_ref, p_ee, force (world, N), point (world contact point)
    (...,3); link (...) int, -1 without an isolated contact; s (...) on-link position;
    q_bit (...) query context; hw_centre (3,), hw_radius, goals (2,3) from the task;
    posterior (...,L) the estimator's link posterior (zeros without an isolated contact);
    rise (...) the contact's rise in s (zeros without contact: the caller masks it).
    """
    has = link >= 0
    v_mag = np.linalg.norm(v_ref, axis=-1)
    f_hat, f_norm = _unit(np.where(has[..., None], force, 0.0), spec.f_min)
    f_norm = np.where(has, f_norm, 0.0)
    cols: list[Array] = [v_mag[..., None]]
    if spec.representation == "canonical":
        cols += [project(E, f_hat), f_norm[..., None]]
    else:
        v_hat, _ = _unit(v_ref, spec.canonical.eps_ref)
        cols += [f_hat, f_norm[..., None], p_ee, v_hat]
    # Workspace and escape geometry from the estimated contact point (Eq. 15-16). Cosines are
    # frame-independent, so comparing in world equals comparing after projection by E^T.
    rel = np.where(has[..., None], point - hw_centre, 0.0)
    d_hw = np.where(has, hw_radius - np.linalg.norm(rel, axis=-1), 0.0)
    u_esc, _ = _unit(rel, 1e-9)
    a_esc = _cos(f_hat, u_esc)
    ray0, _ = _unit(goals[0] - p_ee, 1e-9)
    ray1, _ = _unit(goals[1] - p_ee, 1e-9)
    a0, a1 = _cos(f_hat, ray0), _cos(f_hat, ray1)
    cols += [d_hw[..., None], a_esc[..., None], a0[..., None], a1[..., None],
             (a0 - a1)[..., None], np.asarray(q_bit, dtype=float)[..., None]]
    onehot = (link[..., None] == np.arange(spec.n_links)).astype(float)
    cols += [onehot, np.where(has, s, 0.0)[..., None]]
    post = np.zeros(link.shape + (spec.n_links,)) if posterior is None else \
        np.where(has[..., None], posterior, 0.0)
    cols += [post]
    cols += [np.zeros(link.shape + (1,)) if rise is None else
             np.broadcast_to(np.asarray(rise, float), link.shape)[..., None]]
    return np.concatenate(cols, axis=-1)
