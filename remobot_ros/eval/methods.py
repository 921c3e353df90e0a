"""The methods an evaluation compares, behind one policy interface.

Every method yields a policy with ``reset()`` (between episodes) and
``act(feature) -> int`` (a primitive id), ``feature`` being the (D,) encoding
of the current frame. ReMoBot and its ablations come from the retrieval core
(``remobot_ros.retrieval``; ``VARIANTS`` there maps each ablation name to its
policy options); VINN and BC from :mod:`remobot_ros.eval.baselines`.

A :class:`PolicyRecipe` holds everything needed to build a fresh policy in any
process: the demonstrations, the options, and for BC the trained weights (BC is
trained once, in the parent, so every worker acts with the same network).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from remobot_ros.errors import ConfigError

#: ReMoBot and the ablations of the paper's Table "metric and component ablation".
RETRIEVAL_METHODS: tuple[str, ...] = ("remobot", "dtw", "no_traj", "no_action", "state_only")
#: Baselines on the same features.
BASELINE_METHODS: tuple[str, ...] = ("vinn", "bc")
METHODS: tuple[str, ...] = RETRIEVAL_METHODS + BASELINE_METHODS
#: The method the others are tested against (Fisher's exact test).
REFERENCE_METHOD = "remobot"
#: Column titles in the tables, in the paper's words.
TITLES: dict[str, str] = {
    "remobot": "ReMoBot",
    "dtw": "ReMoBot (DTW)",
    "no_traj": "w/o Traj Sim.",
    "no_action": "w/o Act Sim.",
    "state_only": "State Only",
    "vinn": "VINN",
    "bc": "BC",
}


@runtime_checkable
class Policy(Protocol):
    """What the episode loop needs from a policy."""

    def reset(self) -> None:
        """Forget the episode's history."""
        ...

    def act(self, feature: np.ndarray) -> int:
        """``feature``: (D,) float32 -> primitive id."""
        ...


def parse_methods(text: str) -> list[str]:
    """``"all"`` or a comma-separated list of method names, validated, in order given."""
    if text.strip() == "all":
        return list(METHODS)
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in METHODS]
    if bad or not names:
        raise ConfigError(f"unknown method(s) {bad or text!r}: expected 'all' or some of {METHODS}")
    return names


def retrieval_options(method: str, *, k: int, l: int) -> dict[str, Any]:  # noqa: E741
    """Every ``ReMoBotPolicy`` keyword option of a retrieval method (validated)."""
    import dataclasses

    from remobot_ros.retrieval import VARIANTS, PolicyConfig

    if method not in VARIANTS:
        raise ConfigError(
            f"the retrieval core has no variant {method!r}: it offers {', '.join(VARIANTS)}"
        )
    config = PolicyConfig(**{**dict(VARIANTS[method]), "k": k, "l": l})
    return dataclasses.asdict(config)


class PolicyRecipe:
    """A picklable description of a method's policy (module doc).

    Args:
        method: one of :data:`METHODS`.
        demos: the :class:`~remobot_ros.eval.data.DemoSet` to retrieve from / train on.
        config: the run's :class:`~remobot_ros.eval.config.EvalConfig` (k, l, vinn_*, bc_*,
            seed).
    """

    def __init__(self, method: str, demos: Any, config: Any) -> None:
        if method not in METHODS:
            raise ConfigError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
        self.method = method
        self.demos = demos
        self.params: dict[str, Any]
        self._bc: Any = None
        if method in RETRIEVAL_METHODS:
            self.params = retrieval_options(method, k=config.k, l=config.l)
        elif method == "vinn":
            self.params = {"k": config.vinn_k, "temperature": config.vinn_temperature}
        else:
            from remobot_ros.eval.baselines import BCPolicy

            self.params = {
                "hidden": config.bc_hidden,
                "epochs": config.bc_epochs,
                "lr": config.bc_lr,
                "seed": config.seed,
            }
            self._bc = BCPolicy.fit(demos.features, demos.actions, **self.params)

    def build(self) -> Policy:
        """A fresh policy (call ``reset()`` before each episode)."""
        if self.method in RETRIEVAL_METHODS:
            from remobot_ros.retrieval import ReMoBotPolicy

            return ReMoBotPolicy(self.demos.to_retrieval(), **self.params)
        if self.method == "vinn":
            from remobot_ros.eval.baselines import VINNPolicy

            return VINNPolicy(self.demos.features, self.demos.actions, **self.params)
        return self._bc

    def describe(self) -> dict[str, Any]:
        """JSON-ready: the method, its options and (BC) the training loss."""
        out: dict[str, Any] = {"method": self.method, "options": dict(self.params)}
        if self._bc is not None:
            out["train_loss_first_last"] = [self._bc.losses[0], self._bc.losses[-1]]
        return out
