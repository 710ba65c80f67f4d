"""MuJoCo-simulated Panda, a simulated human who corrects it, and the pHRI dataset generator.

Modules, one job each: `robot_files` (the shared Panda description), `scene` (MuJoCo model),
`sensors` (what the arm measures), `layout` (desktop-disassembly layouts), `trajectory` (nominal
paths and IK), `planner_context` (candidate goals and ambiguity), `human` (intent first, then
force), `episode` (one simulated episode), `writer` (HDF5), `dataset` (splits, workers,
shards, manifest) and `cli`.
"""
