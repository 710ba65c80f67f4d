"""Benchmarks and studies: tools that drive the stack from above, never imported by it.

- `suite`: `tatic bench`, tatic_core next to Pinocchio, one table (`cli` registers it).
- `estimator_study`: link isolation and force fit accuracy under sensor noise
  (`python -m tatic.bench.estimator_study`, docs/estimator.md).

The intent model's own latency bench is `tatic.intent.bench`, used by `suite`.
"""
