"""The evaluation harness: episodes, trials over processes, resumable results.

``evaluate(config)`` runs one :class:`~remobot_ros.eval.config.EvalConfig`:

1. loads the demonstrations (bags for the simulator, the scripted expert for the
   toy world) and keeps the first ``demos`` of them;
2. prepares the method's policy once (:class:`~remobot_ros.policies.PolicyRecipe`);
3. runs every trial not yet in ``trials.jsonl`` - serially, in ``workers``
   spawned processes, or as Ray tasks on a cluster (:mod:`remobot_ros.eval.executors`;
   each trial is an independent (task, variation, seed): a fresh environment from
   the factory, ``policy.reset()``), appending one line per finished trial;
4. rewrites ``result.json`` and ``table.md`` after every trial.

Rerunning the same command resumes: finished trials are skipped. A folder made
with another configuration is refused (the message names the differing fields).

An environment factory is ``factory(task, variation=...) -> env`` with the
simulator's interface (``reset(seed=)``, ``step(primitive)``, ``close()``; see
``remobot_ros.eval.toy``). Pass it as ``"module:function"`` (works with spawned
workers) or as a module-level callable.
"""

from __future__ import annotations

import contextlib
import logging
import os
import platform
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.demo_sets import task_bag_dir
from remobot_ros.errors import ConfigError, DatasetError
from remobot_ros.eval import records
from remobot_ros.eval.config import ENVIRONMENTS, EvalConfig, result_config
from remobot_ros.eval.episodes import resolve, run_episode
from remobot_ros.eval.executors import Payload, iter_results
from remobot_ros.eval.progress import ProgressBar
from remobot_ros.policies import REFERENCE_METHOD, DemoSet, EncoderChoice, PolicyRecipe, get_method
from remobot_ros.tasks import TASK_NAMES, get_task

log = logging.getLogger(__name__)
EnvFactory = Callable[..., Any]
#: Version of the results layout written into every run.json.
RESULTS_FORMAT = "remobot_ros.eval/1"
#: where, under ``out``, methods that train keep what they trained (a cache, not results)
CHECKPOINTS_DIR = "checkpoints"


# --- pieces ----------------------------------------------------------------------------
def observed_encoder(config: EvalConfig, *, progress: bool = False) -> EncoderChoice:
    """The encoder the run's method observes through; a method that trains its encoder
    (``TRAINED_ENCODER``), or an encoder trained on the frames (``--encoder byol``), is
    trained here on the run's demonstration frames, its files under
    ``<out>/checkpoints/``."""
    spec = get_method(config.method)
    return spec.prepare_encoder(
        config.method_options,
        config.encoder,
        frames=lambda choice: load_demos(config, encoder=choice.create()),
        seed=config.seed,
        cache_dir=Path(config.out) / CHECKPOINTS_DIR,
        progress=progress,
    )


def _trained_encoder(encoder: Any) -> dict[str, Any]:
    """``{"encoder": ...}``, which weights an encoder trained for the run has (its
    ``describe()``: the checkpoint's file name and loss), for ``run.json``; else ``{}``."""
    describe = getattr(encoder, "describe", None)
    return {"encoder": describe()} if callable(describe) else {}


def method_recipe(config: EvalConfig, demos: DemoSet, *, progress: bool = False) -> PolicyRecipe:
    """The run's method prepared on ``demos`` (a method that trains trains here, seeded
    by the run's seed; one that caches its training keeps it under ``<out>/checkpoints/``)."""
    return PolicyRecipe(
        config.method,
        demos,
        config.method_options,
        seed=config.seed,
        cache_dir=Path(config.out) / CHECKPOINTS_DIR,
        progress=progress,
    )


def env_factory_spec(config: EvalConfig) -> str:
    return ENVIRONMENTS.get(config.env, config.env)


# --- demonstrations --------------------------------------------------------------------
def load_demos(config: EvalConfig, *, encoder: Any | None = None) -> DemoSet:
    """The run's demonstrations: the first ``config.demos`` of :func:`load_all_demos`."""
    return load_all_demos(config, encoder=encoder).first(config.demos)


def load_all_demos(config: EvalConfig, *, encoder: Any | None = None) -> DemoSet:
    """Every demonstration of the configured source (the toy makes ``config.demos``).

    Sources: ``bags`` (``remobot_ros.bags.load_or_build_dataset`` on
    ``<bags>/<task>/``), ``toy`` (the toy expert, seeds 0..n-1) or ``module:func``
    called as ``func(task, encoder=..., n_demos=...)`` returning a ``DemoSet`` or a
    ``RetrievalDataset``. Demonstrations always come from the default variation.

    Raises:
        DatasetError: the features were made by another encoder than the run's.
    """
    encoder = encoder if encoder is not None else config.observed_encoder.create()
    source = config.source
    if source == "toy":
        from remobot_ros.eval.toy import build_demos

        data: Any = build_demos(config.task, encoder=encoder, n_demos=config.demos)
    elif source == "bags":
        from remobot_ros.bags.dataset import load_or_build_dataset
        from remobot_ros.resources import bags_root

        task_dir = task_bag_dir(bags_root(config.bags), config.task, config.demo_set)
        if not task_dir.is_dir():
            source_flag = f" --source {config.demo_set}" if config.demo_set != "scripted" else ""
            raise DatasetError(
                f"no demonstrations of the {config.demo_set} set for {config.task}: {task_dir} "
                f"does not exist; record them with `remobot sim record-demos --task "
                f"{config.task}{source_flag} --count 20 --out {task_dir}` or point --bags at "
                "their root"
            )
        data = DemoSet.from_dataset(load_or_build_dataset(task_dir, encoder=encoder))
        data = _with_bag_seeds(data, task_dir)
    else:
        data = resolve(source)(config.task, encoder=encoder, n_demos=config.demos)
    demos = data if isinstance(data, DemoSet) else DemoSet.from_dataset(data)
    if demos.encoder_id != encoder.id:
        raise DatasetError(
            f"demonstrations were encoded with {demos.encoder_id!r}, the run uses {encoder.id!r}"
        )
    return demos


def _with_bag_seeds(demos: DemoSet, task_dir: Path) -> DemoSet:
    """Add ``episode_seeds`` (read from each bag's metadata) to the provenance."""
    from remobot_ros.bags.reader import read_facts

    names = demos.provenance.get("episode_bags") or []
    seeds = {}
    for episode, name in enumerate(names):
        facts, _status = read_facts(task_dir / name)
        if facts is not None:
            seeds[str(episode)] = int(facts.seed)
    return replace(demos, provenance={**demos.provenance, "episode_seeds": seeds})


def check_seed_overlap(config: EvalConfig, demos: DemoSet) -> None:
    """Refuse a run whose evaluation seeds include a demonstration's seed.

    Raises:
        DatasetError: naming the shared seeds.
    """
    used = {str(e) for e in demos.episode_ids}
    seeds = demos.provenance.get("episode_seeds") or {}
    demo_seeds = {int(v) for k, v in seeds.items() if k in used}
    shared = sorted(demo_seeds & set(config.seeds()))
    if shared:
        raise DatasetError(
            f"evaluation seeds {shared[:5]} are also demonstration seeds: record demonstrations "
            f"with seeds below 1000 or run with another --seed"
        )


# --- a run -----------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class RunResult:
    """A finished (or partly finished) run: its folder, header and trials."""

    out_dir: Path
    header: dict[str, Any]
    trials: list[dict[str, Any]]
    errors: list[dict[str, Any]]

    @property
    def complete(self) -> bool:
        return len(self.trials) == self.header["config"]["trials"] and not self.errors


def summarise(header: dict[str, Any], trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts per stage over the finished trials (``{"n", "stages": {name: count}}``)."""
    stages = get_task(header["config"]["task"]).stages
    ok = [t for t in trials if t.get("error") is None]
    return {
        "n": len(ok),
        "stages": {s: sum(bool(t["stages"][s]) for t in ok) for s in stages},
        "success": sum(bool(t["success"]) for t in ok),
        "mean_steps": round(float(np.mean([t["steps"] for t in ok])), 3) if ok else None,
    }


def _check_resume(out_dir: Path, header: dict[str, Any]) -> dict[str, Any] | None:
    """Write ``run.json``, or check that the one there describes the same run.

    The number of trials may differ: trial i has the same seed whatever the count, so
    a run grows (``--trials 40`` after 20); a smaller count leaves it as it is.

    Returns the header already there (a resumed run), or None (a new run).
    """
    path = out_dir / "run.json"
    if not path.exists():
        records.write_json_atomic(path, header)
        return None
    old: dict[str, Any] = records.read_json(path)
    stored = result_config(old.get("config", {}))
    diff = [
        f"{name}: {stored.get(name)!r} -> {value!r}"
        for name, value in header["config"].items()
        if name != "trials" and stored.get(name) != value
    ]
    for key in ("encoder_id", "policy"):
        if old.get(key) != header[key]:
            diff.append(f"{key} differs")
    if demo_identity(old.get("demonstrations", {})) != demo_identity(header["demonstrations"]):
        diff.append("the demonstrations differ (episodes or bag digests)")
    if diff:
        raise ConfigError(
            f"{out_dir} holds results of another configuration ({'; '.join(diff)}): "
            "choose another --out or remove that folder"
        )
    return old


def _recorded_trials(out_dir: Path, first: dict[str, Any]) -> int:
    """The trial count a run was last asked for (``result.json``, else ``run.json``)."""
    count = int(first.get("config", {}).get("trials", 0))
    path = out_dir / "result.json"
    if path.exists():
        with contextlib.suppress(OSError, ValueError, TypeError):
            count = max(count, int(records.read_json(path).get("config", {}).get("trials", 0)))
    return count


def _summary_current(out_dir: Path, config: EvalConfig) -> bool:
    """Whether ``result.json`` exists and summarises ``config.trials`` trials."""
    path = out_dir / "result.json"
    if not path.exists():
        return False
    try:
        return records.read_json(path).get("config", {}).get("trials") == config.trials
    except (OSError, ValueError):
        return False


def demo_identity(summary: dict[str, Any]) -> tuple[Any, Any]:
    """What identifies a run's demonstrations: the episodes used and the source bags' digests."""
    bags = summary.get("provenance", {}).get("bags") or []
    return summary.get("episodes"), [(b.get("name"), b.get("sha256")) for b in bags]


def _finish(result: RunResult) -> None:
    from remobot_ros.eval.report import run_table

    trials = sorted(result.trials, key=lambda t: t["index"])
    summary = {
        **result.header,
        "complete": result.complete,
        "summary": summarise(result.header, trials),
        "errors": result.errors,
        "trials": trials,
    }
    records.write_json_atomic(result.out_dir / "result.json", summary)
    records.write_text_atomic(result.out_dir / "table.md", run_table(summary) + "\n")


def evaluate(
    config: EvalConfig,
    *,
    env_factory: str | EnvFactory | None = None,
    demos: DemoSet | None = None,
    progress: bool = True,
) -> RunResult:
    """Run (or resume) one evaluation; see the module doc. Returns the run's trials."""
    out_dir = Path(config.out) / config.run_name
    out_dir.mkdir(parents=True, exist_ok=True)
    choice = observed_encoder(config, progress=progress)
    encoder = choice.create()
    demos = load_demos(config, encoder=encoder) if demos is None else demos.first(config.demos)
    if demos.encoder_id != encoder.id:
        raise DatasetError(
            f"the demonstrations given were encoded with {demos.encoder_id!r}, but "
            f"{config.method} observes through {encoder.id!r}: pass none (the run loads them "
            "through its encoder) or ones encoded by it"
        )
    check_seed_overlap(config, demos)
    recipe = method_recipe(config, demos, progress=progress)
    factory = env_factory if env_factory is not None else env_factory_spec(config)
    workers = config.workers or _cores()
    header = {
        "format": RESULTS_FORMAT,
        "config": config.fingerprint(),
        "env_factory": factory if isinstance(factory, str) else _callable_name(factory),
        "encoder_id": encoder.id,
        **_trained_encoder(encoder),
        "policy": recipe.describe(),
        "demonstrations": demos.summary(),
        "git": records.git_commit(),
        "seeds": "trial i: env seed 1000 * (seed + 1) + i; demonstrations use seeds < 1000",
        "session": {  # how this invocation ran; not part of the run's identity
            "workers": workers,
            "executor": config.executor,
            **({"address": config.address} if config.address else {}),
            "out": str(config.out),
            "bags": str(config.bags),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
    }
    first = _check_resume(out_dir, header)
    if first is not None and _recorded_trials(out_dir, first) > config.trials:
        # a run grows, never shrinks: a smaller --trials runs nothing and changes nothing
        config = replace(config, trials=_recorded_trials(out_dir, first))
        header["config"] = config.fingerprint()
    jsonl = out_dir / "trials.jsonl"
    previous = records.read_jsonl(jsonl, repair=True)
    finished = {
        t["index"]: t for t in previous if t.get("error") is None and t["index"] < config.trials
    }
    jobs = [(i, s) for i, s in enumerate(config.seeds()) if i not in finished]
    trials = list(finished.values())
    if not jobs and _summary_current(out_dir, config):
        # nothing to run: keep the summary as written by the sessions that ran the trials
        return RunResult(out_dir=out_dir, header=header, trials=trials, errors=[])
    if first is not None and first.get("git") != header["git"]:
        header["git_started"] = first.get("git")  # trials before this session ran there
    errors: list[dict[str, Any]] = []
    bar = (
        ProgressBar(total=config.trials, label=config.run_name, done=len(finished))
        if progress and jobs
        else None
    )
    payload = Payload(config=config, recipe=recipe, env_factory=factory, encoder=choice)
    for record in iter_results(
        payload, jobs, workers=workers, executor=config.executor, address=config.address
    ):
        records.append_jsonl(jsonl, record)
        (errors if record.get("error") else trials).append(record)
        if bar is not None:
            bar.update(success=bool(record.get("success")))
        _finish(RunResult(out_dir=out_dir, header=header, trials=trials, errors=errors))
    if bar is not None:
        bar.close()
    result = RunResult(out_dir=out_dir, header=header, trials=trials, errors=errors)
    _finish(result)
    return result


def _cores() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _callable_name(fn: Callable[..., Any]) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


def smoke(
    *,
    task: str = TASK_NAMES[0],
    method: str = REFERENCE_METHOD,
    env: str = "sim",
    out: str,
    trials: int = 2,
    demos: int | None = None,
    progress: bool = False,
    **options: Any,
) -> RunResult:
    """The CI smoke evaluation: ``trials`` episodes, serial; raises if a trial errors.

    ``smoke(env="sim", out=tmp)`` runs ReMoBot on the first task in the
    real simulator on the bags in ``bags/`` (``bags=`` to change); ``env="toy"`` the
    toy world. ``demos=None`` uses every demonstration there, at most 20.
    """
    config = EvalConfig(
        task=task, method=method, env=env, out=out, trials=trials, workers=1, **options
    )
    everything = load_all_demos(config)
    if demos is None:
        demos = min(20, len(everything.episode_ids))
    result = evaluate(replace(config, demos=demos), demos=everything, progress=progress)
    if result.errors:
        raise ConfigError(f"smoke evaluation had failing trials: {result.errors[0]['error']}")
    return result


__all__ = [
    "RunResult",
    "evaluate",
    "load_all_demos",
    "load_demos",
    "resolve",
    "run_episode",
    "smoke",
    "summarise",
]
