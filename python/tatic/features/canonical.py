"""The paper's canonical interaction frame (Sec. IV-C, Eq. 11-14), pure numpy.

E[t] = [e1 e2 e3] has e1 along the reference velocity (held through slow phases), e3 close to
world up and e2 lateral. Projecting forces and directions with E^T removes the global
translation and yaw of a layout while keeping "along the motion / sideways / up" meaning.
Used by the dataset generator (canonical-frame ground truth) and by the feature pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

Z_HAT = np.array([0.0, 0.0, 1.0])
E_Y = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class CanonicalParams:
    eps_ref: float = 1e-3  # m/s; below this the reference is "stopped" and e1 is held (Eq. 11)
    eps_cross: float = 0.1  # |z x e1| below this: e1 nearly vertical, use the EE y axis (Eq. 12)
    lambda_e: float = 0.2  # geodesic smoothing gain per step (Eq. 14); 1 = no smoothing
    degenerate_tol: float = 1e-9  # |a x e1| below this: skip the update (text after Eq. 13)


def skew(w: Array) -> Array:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(w: Array) -> Array:
    """Rodrigues: rotation vector -> rotation matrix."""
    th = float(np.linalg.norm(w))
    k = skew(w)
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + (np.sin(th) / th) * k + ((1.0 - np.cos(th)) / th**2) * (k @ k)


def so3_log(r: Array) -> Array:
    """Rotation matrix -> rotation vector, stable near 0 and pi."""
    c = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(c))
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if th < 1e-9:
        return 0.5 * v
    if np.pi - th < 1e-6:
        # Near pi the antisymmetric part vanishes; take the axis from the symmetric part.
        b = (r + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(b), 0.0, None))
        i = int(np.argmax(axis))
        axis = b[:, i] / np.sqrt(max(b[i, i], 1e-300))
        return th * axis / np.linalg.norm(axis)
    return th / (2.0 * np.sin(th)) * v


def cross3(a: Array, b: Array) -> Array:
    """a x b of two 3-vectors: np.cross's own products and differences, in the same order
    (so the same bits), without its general-shape machinery, which costs ~10x more on one
    pair (this runs three times per semantic step, in the daemon's feature step too)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def raw_basis(e1: Array, r_ee: Array | None, p: CanonicalParams) -> Array | None:
    """Eq. 12-13: orthonormal basis from a forward axis; None when degenerate."""
    a = Z_HAT
    if np.linalg.norm(cross3(Z_HAT, e1)) <= p.eps_cross:
        a = (r_ee @ E_Y) if r_ee is not None else E_Y
    c = cross3(a, e1)
    n = float(np.linalg.norm(c))
    if n < p.degenerate_tol:
        return None
    e2 = c / n
    e3 = cross3(e1, e2)
    return np.column_stack([e1, e2, e3])


class CanonicalFrame:
    """Streaming Eq. 11-14: call `update` once per semantic step, in order.

    Causal, so the daemon and the dataset pipeline see the same frame from the first step:
    until the reference has moved, e1 is `initial_forward` (world x unless given: the caller
    may pass the planned path's first direction); at the first moving sample the frame is
    re-initialised to that sample's raw basis, as the paper initialises E[0] = E~[0] from the
    first nonzero reference velocity, and smoothed (Eq. 14) from then on.
    """

    def __init__(self, params: CanonicalParams | None = None,
                 initial_forward: Array | None = None) -> None:
        self.p = params or CanonicalParams()
        fb = np.asarray(initial_forward if initial_forward is not None else [1.0, 0.0, 0.0],
                        dtype=float)
        self._fallback = fb / np.linalg.norm(fb)
        self.e1: Array | None = None
        self.E: Array | None = None

    def reset(self) -> None:
        self.e1 = None
        self.E = None

    def update(self, v_ref: Array, r_ee: Array | None = None) -> Array:
        v = np.asarray(v_ref, dtype=float)
        speed = float(np.linalg.norm(v))
        first_motion = False
        if speed > self.p.eps_ref:
            first_motion = self.e1 is None
            self.e1 = v / speed
        e1 = self.e1 if self.e1 is not None else self._fallback
        e_raw = raw_basis(e1, r_ee, self.p)
        if e_raw is None:
            e_raw = self.E if self.E is not None else np.eye(3)
        if self.E is None or self.e1 is None or first_motion:
            self.E = e_raw
        else:
            self.E = self.E @ so3_exp(self.p.lambda_e * so3_log(self.E.T @ e_raw))
        return self.E.copy()


def frames(v_ref: Array, r_ee: Array | None = None,
           params: CanonicalParams | None = None,
           initial_forward: Array | None = None) -> Array:
    """Batch Eq. 11-14 over a sequence: v_ref (T,3), r_ee (T,3,3) or None -> E (T,3,3).

    Exactly the streaming `CanonicalFrame` run over the sequence (causal: a step never sees
    a later sample), so labels made offline and features made online share one frame.
    """
    v = np.asarray(v_ref, dtype=float)
    cf = CanonicalFrame(params, initial_forward=initial_forward)
    out = np.empty((v.shape[0], 3, 3))
    for t in range(v.shape[0]):
        out[t] = cf.update(v[t], None if r_ee is None else r_ee[t])
    return out


def project(e: Array, vec: Array) -> Array:
    """proj_t(v) = E[t]^T v, batched: E (...,3,3), v (...,3)."""
    return np.einsum("...ji,...j->...i", e, vec)
