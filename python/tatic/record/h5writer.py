"""Episode files: HDF5, self-describing, deterministic (same inputs -> same bytes).

HDF5 stores creation/modification times in object headers by default; every group and
dataset here is created with time tracking off, fixed chunk shapes and fixed attribute order,
so a regenerated episode is byte-identical. Layout: docs/dataset.md, "Episode file".
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

SCHEMA = "tatic.episode/1"


class DeterministicWriter:
    def __init__(self, path: Path, compression: int, compact: bool = False) -> None:
        """`compact`: one chunk per array in the HDF5 1.10 format, whose single-chunk index
        needs no B-tree (about 2 kB of file per array less; any HDF5 >= 1.10 reads it)."""
        self.path = path
        self.tmp = path.with_name(path.name + ".part")
        self.compression = compression
        self.compact = compact
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        lib = h5py.h5f.LIBVER_V110 if compact else h5py.h5f.LIBVER_V18
        fapl.set_libver_bounds(lib, lib)
        fcpl = h5py.h5p.create(h5py.h5p.FILE_CREATE)
        fcpl.set_obj_track_times(False)
        fid = h5py.h5f.create(str(self.tmp).encode(), h5py.h5f.ACC_TRUNC, fapl=fapl, fcpl=fcpl)
        self.f = h5py.File(fid)
        self._groups: dict[str, h5py.Group] = {}

    def group(self, name: str) -> h5py.Group:
        # Looked up once per group: an h5py lookup by name costs ~0.1 ms, and an episode
        # writes some 50 arrays and attribute sets into a dozen groups.
        g = self._groups.get(name)
        if g is not None:
            return g
        if name not in self.f:
            gcpl = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
            gcpl.set_obj_track_times(False)
            h5py.h5g.create(self.f.id, name.encode(), gcpl=gcpl)
        g = self._groups[name] = self.f[name]
        return g

    def array(self, group: str, name: str, data: Any, attrs: dict[str, Any] | None = None,
              digits: int | None = None) -> None:
        """`digits`: keep this many decimal digits (HDF5's built-in scale-offset filter, so
        any HDF5 reader decodes it); None stores the values exactly."""
        g = self.group(group) if group else self.f
        arr = np.asarray(data)
        kw: dict[str, Any] = {"track_times": False}
        if arr.ndim >= 1 and arr.size >= 64:
            # Chunk by rows of at most 4096 samples: a fixed function of the shape.
            rows = arr.shape[0] if self.compact else min(arr.shape[0], 4096)
            chunks = (rows,) + arr.shape[1:]
            kw.update(chunks=chunks, compression="gzip", compression_opts=self.compression,
                      shuffle=digits is None)
            # HDF5's scale-offset filter cannot encode NaN (e.g. a contact point outside the
            # contact): such arrays are stored exactly.
            if digits is not None and arr.dtype.kind == "f" and np.isfinite(arr).all():
                kw["scaleoffset"] = digits
            else:
                kw["shuffle"] = True
        ds = g.create_dataset(name, data=arr, **kw)
        for k, v in (attrs or {}).items():
            ds.attrs[k] = v

    def attrs(self, group: str, values: dict[str, Any]) -> None:
        g = self.group(group) if group else self.f
        for k, v in values.items():
            if v is None:
                continue
            g.attrs[k] = v

    def close(self) -> None:
        self.f.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self.f.close()
        finally:
            if self.tmp.exists():
                self.tmp.unlink()
