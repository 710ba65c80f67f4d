"""One streaming pipeline: estimator -> windows -> features -> segmenter -> engine -> decision.

The daemon, the features of datasets (training, the feature cache), and evaluation all run
this object: streaming (`Pipeline.push` / `step_block` + `semantic`) or in batch
(`Pipeline.run`), with the same outputs (DESIGN.md, tatic/pipeline).
"""

from tatic.intent.decision import decide_sequence
from tatic.pipeline.core import Block, Pipeline, Run, Step
from tatic.pipeline.episode import (
    Recording,
    episode_features,
    features_of,
    read_recording,
    run_recording,
)
from tatic.pipeline.windows import Estimate, Windows

__all__ = ["Block", "Estimate", "Pipeline", "Recording", "Run", "Step", "Windows",
           "decide_sequence", "episode_features", "features_of", "read_recording", "run_recording"]
