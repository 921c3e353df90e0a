"""The evaluation's configuration, and the seed scheme of its trials.

One :class:`EvalConfig` describes one *run*: one task, one method, one
variation, a number of trials. ``remobot eval`` makes its flags from it
(``remobot_ros.config.add_arguments``), and every results file stores it whole.

Seeds. Demonstrations are recorded with episode seeds below
:data:`EVAL_SEED_BASE` (the toy expert and the bag generator use 0, 1, ...).
Trial ``i`` of a run with ``--seed S`` resets the environment with seed
``EVAL_SEED_BASE * (S + 1) + i`` (``S = 0``: 1000, 1001, ...; ``S = 1``: 2000,
...), so evaluation episodes never repeat a demonstration and runs with
different ``--seed`` never share an episode. ``S`` also seeds BC's training.

Demonstration sets (``remobot_ros.demo_sets``). A run is keyed by its set as by
task and method: ``demo_set`` is part of the fingerprint, and a set other than
``scripted`` ends the run's folder name (``...-s0-human-model``). Runs recorded
before runs named their set hold no ``demo_set``: :func:`result_config` reads them
as ``scripted`` (:data:`LEGACY_DEFAULTS`), the only set there was.

Executors. ``executor`` picks how trials run: ``process`` (the local process pool,
the default) or ``ray`` (Ray tasks on a cluster at ``address``); neither changes a
trial's result, so neither is part of the fingerprint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from remobot_ros.config import flat, groups, option, settings, takes_any_name, validate
from remobot_ros.demo_sets import DEFAULT_DEMO_SET, demo_set_option
from remobot_ros.encoders import DEFAULT_ENCODER, encoder_option
from remobot_ros.errors import ConfigError
from remobot_ros.policies import EncoderChoice, MethodOptions, get_method, method_option
from remobot_ros.resources import BAGS_FOLDER
from remobot_ros.tasks import get_task, task_option, variation_option

#: First evaluation seed; demonstrations use seeds below it.
EVAL_SEED_BASE = 1000
#: Built-in environments: name -> ``module:factory`` (``factory(task, variation=...)``).
ENVIRONMENTS: dict[str, str] = {
    "sim": "sim_bridge.env:make_env",
    "toy": "remobot_ros.eval.toy:make_env",
}
#: Where each built-in environment's demonstrations come from by default.
DEFAULT_DATASETS: dict[str, str] = {"sim": "bags", "toy": "toy"}
#: The sweeps of :mod:`remobot_ros.eval.sweeps`.
SWEEP_KINDS: tuple[str, ...] = ("demos", "kl", "variations", "encoders")
#: Fields that do not change results (left out of a run's fingerprint). The bags'
#: folder is a location: the bags' digests are compared instead (runner._check_resume).
NON_RESULT_FIELDS = frozenset({"workers", "out", "bags", "executor", "address"})
#: the option group whose K and L name every run's folder
RETRIEVAL_GROUP = "remobot"
#: How trials are run (``remobot_ros.eval.executors``).
EXECUTORS: tuple[str, ...] = ("process", "ray")
#: Fields added to the fingerprint after runs were recorded, with the value every
#: earlier run had (a header without the field is read with it).
LEGACY_DEFAULTS: dict[str, Any] = {"demo_set": DEFAULT_DEMO_SET, "encoder": DEFAULT_ENCODER}


def result_config(config: dict[str, Any]) -> dict[str, Any]:
    """A run's stored config (``run.json``/``result.json``) with :data:`LEGACY_DEFAULTS`
    filled in, so runs recorded before a field existed compare and filter like new ones."""
    return {**LEGACY_DEFAULTS, **config}


def eval_seed(run_seed: int, index: int) -> int:
    """Environment seed of trial ``index`` (0-based) of a run seeded ``run_seed``."""
    if not 0 <= index < EVAL_SEED_BASE:
        raise ConfigError(f"trial index must be in 0..{EVAL_SEED_BASE - 1}, got {index!r}")
    return EVAL_SEED_BASE * (run_seed + 1) + index


@takes_any_name
@dataclass(frozen=True, kw_only=True)
class EvalConfig:
    """One evaluation run (see the module doc for seeds).

    Every method's options are here (``options``: ``--remobot.k``, ``--vinn.k``,
    ``--bc.epochs``, ...; the flat names of before, ``--k``, ``--vinn-k``, still work);
    a run uses its method's (:attr:`method_options`).
    """

    task: str = task_option("task (CLI: also a,b or all)")
    method: str = method_option(help="method (CLI: also a,b or all)")
    trials: int = option(40, "evaluation episodes", minimum=1, maximum=EVAL_SEED_BASE)
    demos: int = option(20, "demonstrations used (the first n by seed)", minimum=1)
    seed: int = option(
        0, "run seed: trial i uses env seed 1000*(seed+1)+i; seeds training", minimum=0
    )
    variation: str = variation_option()
    encoder: str = encoder_option()
    env: str = option("sim", "environment: sim, toy or module:factory")
    dataset: str = option("", "demonstrations: '' (the env's default), bags, toy or module:func")
    demo_set: str = demo_set_option(
        "demonstration set of the bags (scripted: <bags>/<task>/, human-model: "
        "<bags>/<task>/human-model/)"
    )
    bags: str = option(BAGS_FOLDER, "root folder of the demonstration bags (bags/<task>/)")
    max_steps: int | None = option(
        None, "episode step limit (default: the task's max_steps)", minimum=1
    )
    workers: int = option(
        1, "parallel trial processes (0: one per CPU core; not used by ray)", minimum=0
    )
    executor: str = option(
        EXECUTORS[0],
        "how trials run: process (local pool) or ray (a cluster)",
        choices=EXECUTORS,
        label="executor",
    )
    address: str = option(
        "", "Ray cluster address (--executor ray; '': RAY_ADDRESS or the local node's cluster)"
    )
    out: str = option("results", "root folder of the results (one sub-folder per run)")
    options: MethodOptions = groups(MethodOptions, "every registered method's options")

    def __post_init__(self) -> None:
        validate(self)
        if self.env not in ENVIRONMENTS and ":" not in self.env:
            raise ConfigError(
                f"unknown env {self.env!r}: expected {', '.join(ENVIRONMENTS)} or module:factory"
            )
        if self.demo_set != DEFAULT_DEMO_SET and self.source != "bags":
            raise ConfigError(
                f"demo_set {self.demo_set!r} names bags, but the demonstrations come from "
                f"{self.source!r}: use --dataset bags (or --demo-set {DEFAULT_DEMO_SET})"
            )
        if self.address and self.executor != "ray":
            raise ConfigError(f"address {self.address!r} needs --executor ray")

    @property
    def source(self) -> str:
        """Where the demonstrations come from: ``dataset``, or the environment's default."""
        return self.dataset or DEFAULT_DATASETS.get(self.env, "bags")

    @property
    def method_options(self) -> Any:
        """The options of the run's method (an instance of its config class)."""
        return self.options.of(self.method)

    @property
    def observed_encoder(self) -> EncoderChoice:
        """The encoder the run's method observes through (``encoder`` for a method that
        observes features)."""
        return get_method(self.method).encoder(self.method_options, self.encoder)

    @property
    def step_limit(self) -> int:
        """The episode step limit: ``max_steps`` or the task's."""
        return get_task(self.task).max_steps if self.max_steps is None else self.max_steps

    @property
    def run_name(self) -> str:
        """The run's folder under ``out``: ``<task>/<method>/<variation>-k..-l..-d..-s..``
        then ``-<encoder>`` for an encoder other than the thumbnail and ``-<demo set>`` for
        a set other than ``scripted`` (K and L are ReMoBot's, in every method's folder
        name: a contract with the recorded results)."""
        retrieval = self.options[RETRIEVAL_GROUP]
        name = (
            f"{self.task}/{self.method}/"
            f"{self.variation}-k{retrieval.k}-l{retrieval.l}-d{self.demos}-s{self.seed}"
        )
        if self.encoder != DEFAULT_ENCODER:
            name += f"-{self.encoder}"
        return name if self.demo_set == DEFAULT_DEMO_SET else f"{name}-{self.demo_set}"

    def fingerprint(self) -> dict[str, Any]:
        """What determines the results: every field but :data:`NON_RESULT_FIELDS`, and of
        the methods' options ReMoBot's K and L (in the folder name) and the run's own
        method's. Options go by their former flat names where they have one (``k``,
        ``vinn_k``), as runs recorded them, else by their dotted names."""
        keep = {RETRIEVAL_GROUP, get_method(self.method).options}
        out = {}
        values = flat(self)
        for s in settings(type(self)):
            group = s.name.split(".", 1)[0] if "." in s.name else None
            if s.name in NON_RESULT_FIELDS or (group is not None and group not in keep):
                continue
            out[s.aliases[0] if s.aliases else s.name] = values[s.name]
        return out

    def seeds(self) -> list[int]:
        """Environment seed of every trial, in trial order."""
        return [eval_seed(self.seed, i) for i in range(self.trials)]
