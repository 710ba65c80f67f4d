"""Features at the semantic rate (Sec. IV-C, Eq. 11-17): canonical frame, five blocks, query bit.

`OnlineFeatures` runs one semantic step at a time (the daemon); `tatic.features.dataset`
computes the same features for whole recorded episodes (training, evaluation).
"""

from tatic.features.online import FeatureStep, OnlineFeatures, SemanticInput, TaskContext
from tatic.features.spec import FeatureSpec, QueryParams

__all__ = ["FeatureSpec", "FeatureStep", "OnlineFeatures", "QueryParams", "SemanticInput",
           "TaskContext"]
