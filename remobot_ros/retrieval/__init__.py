"""ReMoBot's retrieval core: the dataset of demonstration states and the policy.

::

    from remobot_ros.retrieval import RetrievalDataset, ReMoBotPolicy
    ds = RetrievalDataset.from_arrays(features, actions, episodes)
    policy = ReMoBotPolicy(ds, k=10, l=5)
    policy.reset()
    action_id = policy.act(feature)   # feature: (D,) -> int primitive id

The decision rule is ``shared/ReMoBot.md``. Importing this package imports
neither POT nor torch; POT is imported when an OT policy is created.
"""

from __future__ import annotations

from remobot_ros.errors import DatasetError, PolicyError
from remobot_ros.retrieval.dataset import RetrievalDataset
from remobot_ros.retrieval.explain import Candidate, Explanation
from remobot_ros.retrieval.policy import METRICS, VARIANTS, PolicyConfig, ReMoBotPolicy

__all__ = [
    "METRICS",
    "VARIANTS",
    "Candidate",
    "DatasetError",
    "Explanation",
    "PolicyConfig",
    "PolicyError",
    "ReMoBotPolicy",
    "RetrievalDataset",
]
