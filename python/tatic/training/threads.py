"""The thread bound of every scikit-learn fit in the offline tools.

HistGradientBoosting runs OpenMP threads, by default one per core; on a shared machine they
spin waiting for each other and a fit takes many times its single-thread wall time. Every fit
runs inside `limited(threads)`: `threads` comes from the tool's config or argument (default 1),
0 means every core (`os.cpu_count()`), and no count exceeds the cores.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from tatic.errors import TaticError

DEFAULT = 1


def resolve(threads: int | None) -> int:
    """The thread count a fit may use: `threads` (None: DEFAULT; 0: every core), at most the
    core count."""
    cores = os.cpu_count() or 1
    n = DEFAULT if threads is None else int(threads)
    if n < 0:
        raise TaticError(f"threads must be >= 0 (0: every core), got {threads}")
    return cores if n == 0 else min(n, cores)


@contextmanager
def limited(threads: int | None) -> Iterator[int]:
    """Bound the OpenMP and BLAS thread pools to `resolve(threads)` inside the block; yields
    the bound."""
    # scikit-learn's compiled modules first: threadpoolctl limits only the runtimes already
    # loaded, and HistGradientBoosting's OpenMP runtime loads with sklearn.ensemble.
    import sklearn.ensemble  # noqa: F401
    from threadpoolctl import threadpool_limits

    n = resolve(threads)
    with threadpool_limits(limits=n):
        yield n
