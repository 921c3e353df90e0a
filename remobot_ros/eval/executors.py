"""How a run's trials are executed: a local process pool, or Ray tasks on a cluster.

:func:`iter_results` yields each trial's record as it finishes, in any order; the
runner appends it to ``trials.jsonl`` and counts it on the progress bar. A trial is
an independent (task, variation, seed) episode with a fresh environment and a
freshly reset policy, so where it runs does not change what it does:

* ``process`` (the default): serial in this process (one worker), or ``workers``
  spawned processes with one BLAS/OpenMP thread each;
* ``ray``: one Ray task per trial (``num_cpus=1``) on the cluster at ``address``
  (``""``: ``RAY_ADDRESS`` or the cluster of this node, as ``ray.init("auto")``);
  the cluster's CPUs decide how many run at once (``workers`` is not used). The payload (the
  config, the demonstrations' features, a trained BC network, the checkpoint of an
  encoder trained for the run) goes into the object store once; each worker process
  builds the policy once per run. Every node needs remobot_ros and the same Ray
  (``pip install 'remobot_ros[ray]'``); neither the bags nor ``--out`` are needed there
  (the features and the weights travel in the payload; a trained encoder's checkpoint is
  written to the node's temporary folder when its path is not there,
  :func:`local_encoder`).

An environment factory marked
:func:`~remobot_ros.eval.episodes.fresh_process_per_trial` (the simulator, whose
episodes carry state within a process) gets one fresh process per trial on either
executor: the pool's workers (``workers`` of them, one even when ``workers`` is 1) each
run one trial and are replaced, Ray's workers exit after one task (``max_calls=1``).

A trial that raises is recorded with its error (retried by the next run). A Ray
task whose worker dies is retried by Ray (``RAY_TASK_RETRIES`` times) and then
recorded with the error, never dropped; a dead process of the local pool stops the
run with an :class:`~remobot_ros.errors.EvaluationError`, the finished trials kept.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import logging
import multiprocessing
import os
import tempfile
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from remobot_ros import atomic
from remobot_ros.errors import ConfigError, EvaluationError
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.episodes import (
    fresh_process_preload,
    needs_fresh_process,
    resolve,
    run_episode,
)
from remobot_ros.policies import EncoderChoice, PolicyRecipe
from remobot_ros.tasks import get_task

log = logging.getLogger(__name__)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: times Ray re-runs a task whose worker process died before recording it as failed
RAY_TASK_RETRIES = 2
Job = tuple[int, int]  # (trial index, environment seed)
#: the encoder option that names a trained encoder's weights file (``byol``)
CHECKPOINT_OPTION = "checkpoint"
#: where a worker writes a checkpoint that came in the payload (under the temporary folder)
CHECKPOINT_CACHE = "remobot_checkpoints"


@dataclass(frozen=True)
class Payload:
    """Everything a trial worker needs, picklable: the run's config, policy and env factory."""

    config: EvalConfig
    recipe: PolicyRecipe
    env_factory: str | Callable[..., Any]
    #: the encoder the method observes through, when it was prepared (trained) for the run
    #: (None: the config's ``observed_encoder``)
    encoder: EncoderChoice | None = None
    #: ``(file name, bytes)`` of the trained encoder's checkpoint, for workers on other
    #: machines (:func:`with_checkpoint`; None: none, or the workers share the driver's files)
    checkpoint: tuple[str, bytes] | None = None
    #: tells a reused (Ray) worker process whether it already holds this run's policy
    token: str = field(default_factory=lambda: uuid.uuid4().hex)


def with_checkpoint(payload: Payload) -> Payload:
    """``payload`` carrying its encoder's checkpoint file (``checkpoint=<path>`` among the
    encoder's options), so a worker that cannot read the driver's ``--out`` still builds
    the same encoder; unchanged when the encoder has no checkpoint."""
    path = dict(payload.encoder.options).get(CHECKPOINT_OPTION) if payload.encoder else None
    if not path:
        return payload
    file = Path(path)
    return dataclasses.replace(payload, checkpoint=(file.name, file.read_bytes()))


def local_encoder(payload: Payload) -> EncoderChoice:
    """The run's encoder choice with a checkpoint this process can read: the driver's
    path where it holds the same bytes (one machine, a shared ``--out``), else a copy of
    the payload's bytes under ``<tmp>/remobot_checkpoints/<sha256[:16]>/<file name>``
    (written once, atomically; the same file name, so the encoder's id and description
    are the driver's)."""
    choice = payload.encoder or payload.config.observed_encoder
    if payload.checkpoint is None:
        return choice
    name, data = payload.checkpoint
    options = dict(choice.options)
    path = Path(options[CHECKPOINT_OPTION])
    with contextlib.suppress(OSError):
        if path.is_file() and path.read_bytes() == data:
            return choice
    digest = hashlib.sha256(data).hexdigest()[:16]
    local = Path(tempfile.gettempdir()) / CHECKPOINT_CACHE / digest / name
    if not (local.is_file() and local.read_bytes() == data):
        local.parent.mkdir(parents=True, exist_ok=True)
        atomic.write_bytes(local, data)
    options[CHECKPOINT_OPTION] = str(local)
    return EncoderChoice(choice.name, tuple(sorted(options.items())))


# --- the trial worker (spawn-safe: module-level state set by an initializer) --------
_WORKER: dict[str, Any] = {}


def _init_worker(payload: Payload) -> None:
    _WORKER.clear()
    _WORKER.update(
        token=payload.token,
        config=payload.config,
        policy=payload.recipe.build(),
        encoder=local_encoder(payload).create(),
        factory=resolve(payload.env_factory),
        stages=get_task(payload.config.task).stages,
    )


def _base(config: EvalConfig, index: int) -> dict[str, Any]:
    return {
        "index": index,
        "task": config.task,
        "variation": config.variation,
        "method": config.method,
    }


def _run_trial(job: Job) -> dict[str, Any]:
    index, seed = job
    cfg: EvalConfig = _WORKER["config"]
    base = _base(cfg, index)
    env = None
    try:
        env = _WORKER["factory"](cfg.task, variation=cfg.variation)
        result = run_episode(
            env,
            _WORKER["policy"],
            _WORKER["encoder"],
            seed=seed,
            max_steps=cfg.step_limit,
            stages=_WORKER["stages"],
        )
        return {**base, **result, "error": None}
    except Exception as exc:  # a crashed trial is recorded and retried on the next run
        log.exception("trial %d (seed %d) failed", index, seed)
        return {**base, "seed": seed, "error": f"{type(exc).__name__}: {exc}"}
    finally:
        if env is not None:
            with contextlib.suppress(Exception):
                env.close()


def _ray_trial(payload: Payload, job: Job) -> dict[str, Any]:
    """One trial in a Ray worker process (the policy is built once per run and process)."""
    if _WORKER.get("token") != payload.token:
        _init_worker(payload)  # (Ray starts its workers with one OpenMP thread per CPU asked)
    return _run_trial(job)


# --- executors -------------------------------------------------------------------------
def iter_results(
    payload: Payload,
    jobs: list[Job],
    *,
    workers: int,
    executor: str = "process",
    address: str = "",
) -> Iterator[dict[str, Any]]:
    """Yield each job's trial record as it finishes (see the module doc).

    Raises:
        ConfigError: an unknown executor.
        EvaluationError: a local worker process died, or no Ray cluster answered.
        MissingDependencyError: ``ray`` is not installed.
    """
    if executor == "process":
        yield from _process_results(payload, jobs, workers)
    elif executor == "ray":
        yield from _ray_results(payload, jobs, address=address)
    else:
        raise ConfigError(f"unknown executor {executor!r}: expected process or ray")


@contextlib.contextmanager
def _single_threaded() -> Iterator[None]:
    """One BLAS/OpenMP thread for what starts inside (the cores go to trials)."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update(dict.fromkeys(_THREAD_VARS, "1"))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: what the fork server of fresh trial processes imports first (then the env's module)
FRESH_PRELOAD: tuple[str, ...] = ("remobot_ros.eval.fresh_preload",)


def _fresh_context(payload: Payload) -> Any:
    """Where one process per trial comes from: a fork server that imported the
    environment's module, the modules its factory names (``preload``) and the policies
    once (a spawned process pays their imports, seconds, per trial), and never ran an
    episode. Spawn where there is no fork server.

    The fork server starts with the first such pool of this process and serves the later
    ones: its children have the environment variables of that moment, not of later ones.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    preload = list(FRESH_PRELOAD)
    if isinstance(payload.env_factory, str):
        preload.append(payload.env_factory.partition(":")[0])
    preload += fresh_process_preload(payload.env_factory)
    ctx.set_forkserver_preload(preload)
    return ctx


def _process_results(payload: Payload, jobs: list[Job], workers: int):
    fresh = needs_fresh_process(payload.env_factory)
    if (workers <= 1 or len(jobs) <= 1) and not fresh:
        _init_worker(payload)
        try:
            for job in jobs:
                yield _run_trial(job)
        finally:
            _WORKER.clear()
        return
    ctx = _fresh_context(payload) if fresh else multiprocessing.get_context("spawn")
    # workers start lazily while jobs are submitted: keep the one-thread environment until then
    with _single_threaded():
        pool = ProcessPoolExecutor(
            max_workers=max(1, min(workers, len(jobs))),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(payload,),
            max_tasks_per_child=1 if fresh else None,
        )
        futures = [pool.submit(_run_trial, job) for job in jobs]
    try:
        for future in as_completed(futures):
            yield future.result()
    except BrokenProcessPool as exc:
        raise EvaluationError(
            f"a trial worker process died ({exc}); the finished trials are saved, "
            "rerun the same command to resume"
        ) from exc
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def connect_ray(address: str = "") -> bool:
    """Connect this process to the Ray cluster at ``address`` (see the module doc).

    Returns True when this call connected (the caller disconnects), False when
    Ray was already initialised here (a test's or an application's instance).

    Raises:
        EvaluationError: no cluster answers at ``address``.
    """
    from remobot_ros.optional import require

    ray = require("ray", purpose="--executor ray")
    if ray.is_initialized():
        return False
    target = address or os.environ.get("RAY_ADDRESS") or "auto"
    try:
        ray.init(address=target, log_to_driver=True)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise EvaluationError(
            f"no Ray cluster at {target!r} ({exc}): start one (`ray start --head` on the head "
            "node, `ray start --address HEAD:6379` on the others) and pass --address HEAD:6379"
        ) from exc
    return True


def _ray_results(payload: Payload, jobs: list[Job], *, address: str):
    from remobot_ros.optional import require

    ray = require("ray", purpose="--executor ray")
    if not jobs:
        return
    connected = connect_ray(address)
    try:
        # max_calls=1: the worker process exits after its trial (fresh_process_per_trial)
        calls = 1 if needs_fresh_process(payload.env_factory) else 0
        trial = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES, max_calls=calls)(_ray_trial)
        payload_ref = ray.put(with_checkpoint(payload))
        running: dict[Any, Job] = {trial.remote(payload_ref, job): job for job in jobs}
        while running:
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                job = running.pop(ref)
                try:
                    record = ray.get(ref)
                except Exception as exc:  # the worker died even after Ray's retries
                    log.error("trial %d (seed %d) was lost on Ray: %s", job[0], job[1], exc)
                    record = {
                        **_base(payload.config, job[0]),
                        "seed": job[1],
                        "error": f"{type(exc).__name__}: {exc}",
                    }
                yield record
    finally:
        for ref in running:  # the run stopped early: do not leave its tasks on the cluster
            with contextlib.suppress(Exception):
                ray.cancel(ref)
        if connected:
            ray.shutdown()


__all__ = [
    "RAY_TASK_RETRIES",
    "Payload",
    "connect_ray",
    "iter_results",
    "local_encoder",
    "with_checkpoint",
]
