"""Compatibility re-export: the canonical frame now lives in `tatic.features.canonical`."""

from tatic.features.canonical import (
    E_Y,
    Z_HAT,
    Array,
    CanonicalFrame,
    CanonicalParams,
    frames,
    project,
    raw_basis,
    skew,
    so3_exp,
    so3_log,
)

__all__ = ["E_Y", "Z_HAT", "Array", "CanonicalFrame", "CanonicalParams", "frames", "project",
           "raw_basis", "skew", "so3_exp", "so3_log"]
