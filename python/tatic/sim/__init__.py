"""MuJoCo-simulated Panda, a simulated human who corrects it, and the pHRI dataset generator.

Modules, one job each: `robot_files` (the shared Panda description), `scene` (MuJoCo model),
`sensors` (what the arm measures), `layout` (desktop-disassembly tasks, read back through the
runtime planner `tatic.planner`), `trajectory` (nominal paths, IK and the Stop hold), `human`
(intent first, then force), `episode` (one simulated episode), `writer` (HDF5), `dataset`
(splits, workers, shards, manifest), `audit` (the benchmark card) and `cli`.
This package may import the runtime (`tatic.planner`, `tatic.monitor`, ...); never the reverse.
"""
