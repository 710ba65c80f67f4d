"""Intent model (Sec. IV-D): the causal multi-task TCN, its training, evaluation and loading.

`load()` and the inference path need numpy and safetensors only; torch is imported by the
training and evaluation modules alone.
"""

from tatic.intent.api import IntentModel, IntentOutput, IntentStream, load

__all__ = ["IntentModel", "IntentOutput", "IntentStream", "load"]
