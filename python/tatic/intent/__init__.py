"""Intent model (Sec. IV-D), the runtime part: the causal multi-task TCN, the trees evaluator,
the streaming state, the commit rule and `load()`.

`load()` and the inference path need numpy and safetensors only. Training, evaluation and
reproduction are offline tools in `tatic.training`, above `tatic.pipeline`; nothing here
imports them.
"""

from tatic.intent.api import IntentModel, IntentOutput, IntentStream, load

__all__ = ["IntentModel", "IntentOutput", "IntentStream", "load"]
