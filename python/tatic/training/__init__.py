"""Offline tools for the intent model, above `tatic.pipeline` in the layering (DESIGN.md).

- `data`: a dataset's feature table (the pipeline's features on every episode) and the
  contact sequences the models see; `train`: the TCN's training; `trees_train`: the trees
  engine's; `evaluate`: `tatic evaluate`'s end-to-end scoring; `reproduce`: the paper's tables;
  `baselines`: the non-temporal learners; `study`: the TCN against tuned trees
  (`python -m tatic.training.study`); `rulefit`: the daemon rule engine's thresholds
  (`python -m tatic.training.rulefit`); `threads`: the thread bound every scikit-learn fit runs
  under; `cli`: `tatic train`, `tatic evaluate`, `tatic reproduce`.

The runtime (`tatic.intent`, `tatic.pipeline`, `tatic.adapt`, the daemon and the drivers) never
imports this package. Nothing is imported here: torch and scikit-learn load with the module
that needs them.
"""
