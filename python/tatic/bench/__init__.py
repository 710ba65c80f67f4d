"""Benchmarks and studies: tools that drive the stack from above, never imported by it.

- `suite`: `tatic bench`, tatic_core next to Pinocchio, the pipeline, the TCN and the daemon
  end to end in one table (`cli` registers it); `record`: its `--json` record and
  `--compare`; `stream`: the synthetic state stream the pipeline and daemon rows run on;
  `pipeline` and `daemon`: those rows (and `python -m tatic.bench.pipeline` on a recording).
- `estimator_study`: link isolation and force fit accuracy under sensor noise
  (`python -m tatic.bench.estimator_study`, docs/estimator.md).

The intent model's own latency bench is `tatic.bench.intent`, used by `suite`.
"""
