"""Replay one trial of a finished run, with pictures: what did the policy do there?

A trial is an independent, deterministic (task, variation, seed) episode, so running
the run's method again on the run's demonstrations repeats it. :func:`replay_trial`
does that and writes, into its own folder (never into the run's):

* ``episode.gif``: body camera beside the third-person view, one frame per state,
  captioned with the step, the primitive and the stages (the demo's layout);
* ``filmstrip.png``: a few of those frames in a grid, for a page or an issue;
* ``replay.json``: the recorded and the replayed trial, the first step where their
  primitives differ (``null``: the replay is the recorded episode), and each
  decision's explanation (for retrieval: the demonstration state it came from and G).

A difference means the code changed since the run (the run's git commit is in
``replay.json``); the demonstrations are checked against the run's bag digests first.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.demo_sets import DEFAULT_DEMO_SET
from remobot_ros.errors import ConfigError, DatasetError
from remobot_ros.eval import records
from remobot_ros.eval.config import NON_RESULT_FIELDS, EvalConfig, result_config
from remobot_ros.tasks import get_task

#: frames in the filmstrip (first and last included)
FILMSTRIP_FRAMES = 6
FILMSTRIP_COLUMNS = 2


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`replay_trial` wrote and found."""

    recorded: dict[str, Any]
    replayed: dict[str, Any]
    first_difference: int | None
    out_dir: Path
    gif: Path
    filmstrip: Path
    #: whether the policy was the run's (a method that trains: same checkpoint and losses)
    same_policy: bool = True

    @property
    def reproduced(self) -> bool:
        return self.first_difference is None


def load_run(run_dir: str | Path) -> tuple[dict[str, Any], dict[int, dict[str, Any]]]:
    """A run folder's header (``run.json``) and its finished trials by index.

    Raises:
        ConfigError: the folder holds no run (names what was expected).
    """
    run_dir = Path(run_dir)
    header_path = run_dir / "run.json"
    if not header_path.is_file():
        raise ConfigError(
            f"{run_dir} is not a run folder (no run.json): expected "
            "<out>/<task>/<method>/<variation>-k..-l..-d..-s.., as written by `remobot eval`"
        )
    header = records.read_json(header_path)
    trials = {
        int(t["index"]): t
        for t in records.read_jsonl(run_dir / "trials.jsonl")
        if t.get("error") is None
    }
    return header, trials


def pick_trial(trials: dict[int, dict[str, Any]], index: int | None) -> dict[str, Any]:
    """Trial ``index``, or (None) the first failed trial.

    Raises:
        ConfigError: no such trial, or no failure to pick.
    """
    if not trials:
        raise ConfigError("the run has no finished trials yet")
    if index is None:
        failed = sorted(i for i, t in trials.items() if not t.get("success"))
        if not failed:
            raise ConfigError(
                f"every one of the {len(trials)} finished trials succeeded: "
                "pass --trial N to replay one"
            )
        return trials[failed[0]]
    if index not in trials:
        raise ConfigError(
            f"trial {index} is not among the run's finished trials "
            f"({min(trials)}..{max(trials)}, {len(trials)} in all)"
        )
    return trials[index]


def first_difference(a: list[str], b: list[str]) -> int | None:
    """The first step (1-based) where two primitive lists differ, or None if equal."""
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return i + 1
    return None if len(a) == len(b) else min(len(a), len(b)) + 1


def filmstrip(frames: list[np.ndarray], *, count: int = FILMSTRIP_FRAMES) -> np.ndarray:
    """``count`` frames (first and last included, evenly spaced) in a grid: (H, W, 3) uint8."""
    if not frames:
        raise ConfigError("no frames for a filmstrip")
    picks = sorted({round(i * (len(frames) - 1) / max(1, count - 1)) for i in range(count)})
    chosen = [frames[i] for i in picks]
    cols = min(FILMSTRIP_COLUMNS, len(chosen))
    rows = math.ceil(len(chosen) / cols)
    h, w = chosen[0].shape[:2]
    sheet = np.full((rows * h + (rows - 1) * 4, cols * w + (cols - 1) * 4, 3), 255, np.uint8)
    for n, frame in enumerate(chosen):
        r, c = divmod(n, cols)
        sheet[r * (h + 4) : r * (h + 4) + h, c * (w + 4) : c * (w + 4) + w] = frame
    return sheet


def explain(policy: Any) -> dict[str, Any] | None:
    """The policy's last decision as JSON-ready data (None when it cannot say).

    Retrieval policies: the winning demonstration state (``from``: "demo E step S")
    and G as (episode, step, in A, score) in rank order; baselines: their own explanation.
    """
    fn = getattr(policy, "explain", None)
    if fn is None:
        return None
    why = fn()
    if hasattr(why, "candidates"):  # a retrieval Explanation
        return {
            "from": f"demo {why.episode} step {why.step}",
            "variant": why.variant,
            "candidates": [[c.episode, c.step, c.in_a, c.score] for c in why.candidates],
        }
    return {k: v for k, v in dict(why).items() if k in ("neighbours", "action", "final_loss")}


def default_out(header: dict[str, Any], index: int) -> Path:
    c = result_config(header["config"])
    name = f"{c['task']}-{c['method']}-{c['variation']}-k{c['k']}-l{c['l']}-d{c['demos']}"
    tail = "" if c["demo_set"] == DEFAULT_DEMO_SET else f"-{c['demo_set']}"
    return Path("out") / "replay" / f"{name}-s{c['seed']}{tail}-trial{index:03d}"


def run_config(run_dir: Path, header: dict[str, Any], *, bags: str | None = None) -> EvalConfig:
    """The recorded run's configuration, serial, its ``out`` the run's results root (so a
    method that trains finds the run's checkpoints under ``<out>/checkpoints/`` and
    loads them instead of training again)."""
    # the run's demonstration set too (a run recorded before sets had names: scripted)
    fields = {
        k: v for k, v in result_config(header["config"]).items() if k not in NON_RESULT_FIELDS
    }
    config = EvalConfig(
        **fields,
        bags=bags or header.get("session", {}).get("bags", "bags"),
        out=str(run_dir),
        workers=1,
    )
    name = Path(config.run_name)  # <out>/<task>/<method>/<key>
    here = Path(run_dir).resolve()
    if here.parts[-len(name.parts) :] == name.parts:
        config = replace(config, out=str(here.parents[len(name.parts) - 1]))
    return config


def replay_trial(
    run_dir: str | Path,
    index: int | None = None,
    *,
    out: str | Path | None = None,
    bags: str | None = None,
    panel_width: int = 320,
    env_factory: str | Callable[..., Any] | None = None,
    progress: Callable[[str], None] | None = None,
) -> ReplayResult:
    """Run trial ``index`` (None: the first failure) of ``run_dir`` again, with pictures.

    Args:
        run_dir: a run folder written by ``remobot eval``.
        index: the trial's index (0-based, as in ``trials.jsonl``).
        out: folder for the files (default ``out/replay/<run>-trial<NNN>``).
        bags: root of the demonstration bags (default: the run's).
        panel_width: width of each picture in the GIF.
        env_factory: override the run's environment factory (tests).
        progress: called with one line per step.

    Raises:
        ConfigError: not a run folder, no such trial, a bad ``panel_width``.
        DatasetError: the demonstrations are not the run's (other bag digests).
    """
    from remobot_ros.episode import EpisodeStatus
    from remobot_ros.eval.runner import (
        demo_identity,
        load_demos,
        method_recipe,
        observed_encoder,
        resolve,
        run_episode,
    )
    from remobot_ros.pictures import StepRecord, downscale, episode_frames, write_gif, write_png

    if not 64 <= panel_width <= 1280:
        raise ConfigError(f"panel_width must be within 64..1280, got {panel_width!r}")
    run_dir = Path(run_dir)
    header, trials = load_run(run_dir)
    trial = pick_trial(trials, index)
    config = run_config(run_dir, header, bags=bags)
    encoder = observed_encoder(config).create()
    demos = load_demos(config, encoder=encoder)
    if demo_identity(demos.summary()) != demo_identity(header["demonstrations"]):
        raise DatasetError(
            f"the demonstrations under {config.bags}/{config.task} are not the ones of "
            f"{run_dir} (episodes or bag digests differ): the replay would be another episode"
        )
    recipe = method_recipe(config, demos)
    policy = recipe.build()
    # a method that trains: the same training as the run's (its checkpoint and losses);
    # an encoder trained for the run (vinn_byol, --encoder byol): the same weights
    same_policy = recipe.describe() == header.get("policy", recipe.describe()) and (
        encoder.id == header.get("encoder_id", encoder.id)
    )
    env = resolve(env_factory or header["env_factory"])(config.task, variation=config.variation)
    task = get_task(config.task)
    steps: list[StepRecord] = []
    decisions: list[dict[str, Any] | None] = []
    reached = dict.fromkeys(task.stages, False)

    def on_step(step: int, obs: np.ndarray, info: dict[str, Any], primitive: str | None) -> None:
        for name, ok in info.get("stages", {}).items():
            reached[name] = reached.get(name, False) or bool(ok)
        status = EpisodeStatus(
            task=config.task,
            variation=config.variation,
            seed=int(trial["seed"]),
            step=step,
            max_steps=config.step_limit,
            primitive=primitive,
            stages=dict(reached),
            noop=bool(info.get("noop", False)),
            noop_reason=info.get("noop_reason"),
        )
        external = None
        if hasattr(env, "render_external"):
            height = round(panel_width * 3 / 4)
            external = np.asarray(env.render_external(width=panel_width, height=height))
        body = downscale(np.asarray(obs, dtype=np.uint8), panel_width)
        steps.append(StepRecord(status=status, body=body, external=external))
        why = explain(policy) if primitive is not None else None
        decisions.append(why)
        if progress is not None:
            marks = " ".join(f"{n}={'y' if v else 'n'}" for n, v in reached.items())
            source = f"  <- {why['from']}" if why and "from" in why else ""
            progress(f"step {step:3d} {primitive or 'reset':16s} {marks}{source}")

    try:
        replayed = run_episode(
            env,
            policy,
            encoder,
            seed=int(trial["seed"]),
            max_steps=config.step_limit,
            stages=task.stages,
            on_step=on_step,
        )
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()
    last = steps[-1].status
    last.done, last.success = True, bool(replayed["success"])
    last.stages = dict(replayed["stages"])
    last.terminated, last.truncated = bool(replayed["terminated"]), bool(replayed["truncated"])
    frames = episode_frames(steps)
    out_dir = Path(out) if out is not None else default_out(header, int(trial["index"]))
    out_dir.mkdir(parents=True, exist_ok=True)
    gif = write_gif(frames, out_dir / "episode.gif")
    strip = write_png(filmstrip(frames), out_dir / "filmstrip.png")
    diff = first_difference(list(trial["actions"]), list(replayed["actions"]))
    records.write_json_atomic(
        out_dir / "replay.json",
        {
            "run": str(run_dir),
            "trial": int(trial["index"]),
            "config": header["config"],
            "run_git": header.get("git"),
            "replay_git": records.git_commit(),
            "reproduced": diff is None,
            "first_difference": diff,
            "same_policy": same_policy,
            "recorded": trial,
            "replayed": replayed,
            "decisions": decisions[1:],
            "files": {"gif": gif.name, "filmstrip": strip.name},
        },
    )
    return ReplayResult(
        recorded=trial,
        replayed=replayed,
        first_difference=diff,
        out_dir=out_dir,
        gif=gif,
        filmstrip=strip,
        same_policy=same_policy,
    )


__all__ = [
    "ReplayResult",
    "filmstrip",
    "first_difference",
    "load_run",
    "pick_trial",
    "replay_trial",
]
