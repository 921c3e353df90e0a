"""The Ray executor against the process pool, on a local Ray instance that stays on loopback.

The instance is started by the fixture below with Ray's own single-machine mode
(``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``: every Ray server binds 127.0.0.1, as Ray
does on a laptop), ``_node_ip_address="127.0.0.1"``, no dashboard and usage stats
off (``RAY_USAGE_STATS_ENABLED=0``); the first test reads the listening sockets of
every process the instance started from ``/proc`` and checks they are all loopback.
"""

from __future__ import annotations

import ipaddress
import os
import subprocess
import sys
from pathlib import Path

import pytest

from remobot_ros.encoders import get_encoder
from remobot_ros.errors import EvaluationError
from remobot_ros.eval import records
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.executors import connect_ray
from remobot_ros.eval.runner import evaluate
from remobot_ros.eval.toy import ToyEnv, build_demos

HERE = Path(__file__).resolve().parent
DIE_FILE = "REMOBOT_TEST_DIE_FILE"


def dying_env(task, variation="default"):
    """A toy env whose worker process dies at env seed 1002 while the file named by
    ``REMOBOT_TEST_DIE_FILE`` exists (a crash Ray sees, not an exception)."""
    env = ToyEnv(task, variation=variation)
    original = env.reset

    def reset(*, seed=None):
        flag = os.environ.get(DIE_FILE)
        if seed == 1002 and flag and Path(flag).exists():
            os._exit(3)
        return original(seed=seed)

    env.reset = reset
    return env


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A local Ray instance on loopback (see the module doc); yields its GCS address."""
    saved = dict(os.environ)
    die = tmp_path_factory.mktemp("ray") / "die"
    os.environ.update(
        {
            "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
            "RAY_USAGE_STATS_ENABLED": "0",
            DIE_FILE: str(die),
            # the workers import this module (dying_env) by name
            "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
        }
    )
    import ray  # after the environment above: Ray reads it when first imported
    from ray._private import ray_constants

    assert ray_constants.ENABLE_RAY_CLUSTER is False, "ray was imported before the fixture"
    context = ray.init(
        num_cpus=2,
        include_dashboard=False,
        _node_ip_address="127.0.0.1",
        log_to_driver=False,
        configure_logging=False,
    )
    try:
        yield {"address": context.address_info["gcs_address"], "die": die}
    finally:
        ray.shutdown()
        os.environ.clear()
        os.environ.update(saved)


def _descendants(pid: int) -> list[int]:
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = [], [pid]
    while frontier:
        children = [c for c, p in parents.items() if p in frontier]
        found += children
        frontier = children
    return found


def _listening(pids: list[int]) -> list[str]:
    """Local addresses of the TCP sockets in LISTEN state held by ``pids`` (from /proc)."""
    inodes: set[str] = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    addresses = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # 0A: LISTEN
                raw = bytes.fromhex(cols[1].split(":")[0])
                words = [raw[i : i + 4][::-1] for i in range(0, len(raw), 4)]
                addresses.append(str(ipaddress.ip_address(b"".join(words))))
    return addresses


def test_the_local_instance_listens_on_loopback_only(cluster):
    addresses = _listening(_descendants(os.getpid()))
    assert len(addresses) >= 3  # gcs_server, raylet (two ports), ...
    for address in addresses:
        ip = ipaddress.ip_address(address)
        ip = ip.ipv4_mapped or ip if isinstance(ip, ipaddress.IPv6Address) else ip
        assert ip.is_loopback, f"a Ray process listens on {address}"
    assert cluster["address"].startswith("127.0.0.1:")


@pytest.fixture(scope="module")
def demos():
    return build_demos("table_uncover", encoder=get_encoder("thumbnail"), n_demos=8)


def _config(out, **kw) -> EvalConfig:
    base = {"task": "table_uncover", "env": "toy", "trials": 4, "demos": 8, "out": str(out)}
    return EvalConfig(**{**base, **kw})


def _strip(trials):
    return sorted(
        ({k: v for k, v in t.items() if k != "wall_s"} for t in trials), key=lambda t: t["index"]
    )


@pytest.mark.parametrize("method", ["remobot", "bc"])
def test_ray_gives_the_process_pools_trials(cluster, tmp_path, demos, method):
    pool = evaluate(_config(tmp_path / "p", method=method, workers=2), demos=demos, progress=False)
    on_ray = evaluate(
        _config(tmp_path / "r", method=method, executor="ray"), demos=demos, progress=False
    )
    assert on_ray.complete
    assert _strip(on_ray.trials) == _strip(pool.trials)
    header = records.read_json(on_ray.out_dir / "result.json")
    assert header["session"]["executor"] == "ray"
    assert "executor" not in header["config"]  # where trials ran is no part of the result


def test_a_trained_encoder_gives_the_pools_trials_on_ray(cluster, tmp_path):
    """VINN (BYOL), a tiny BYOL: the checkpoint travels in the payload (a worker on another
    node has no ``<out>``; test_policy_vinn_byol builds the encoder from those bytes)."""
    from remobot_ros.policies import MethodOptions

    tiny = {"width": 16, "height": 12, "channels": 4, "dim": 8, "epochs": 4, "batch_size": 16}
    kw = {"method": "vinn_byol", "options": MethodOptions(vinn_byol=tiny), "demos": 4}
    pool = evaluate(_config(tmp_path / "p", workers=2, **kw), progress=False)
    on_ray = evaluate(_config(tmp_path / "r", executor="ray", **kw), progress=False)
    assert on_ray.complete
    assert not on_ray.errors
    assert on_ray.header["encoder_id"] == pool.header["encoder_id"]
    assert _strip(on_ray.trials) == _strip(pool.trials)


def test_a_factory_marked_fresh_process_gets_a_new_ray_worker_per_trial(cluster, tmp_path, demos):
    """Episodes that leak state within a process (leaky_env_support): marked
    ``fresh_process_per_trial``, each Ray worker runs one trial and exits, and every trial
    is the plain toy's."""
    plain = evaluate(_config(tmp_path / "p", workers=2), demos=demos, progress=False)
    on_ray = evaluate(
        _config(tmp_path / "r", executor="ray"),
        env_factory="leaky_env_support:fresh_leaky_env",
        demos=demos,
        progress=False,
    )
    assert on_ray.complete
    assert _strip(on_ray.trials) == _strip(plain.trials)


def test_a_ray_run_resumes_and_grows(cluster, tmp_path, demos):
    first = evaluate(_config(tmp_path, executor="ray", trials=2), demos=demos, progress=False)
    assert len(first.trials) == 2
    grown = evaluate(_config(tmp_path, executor="ray"), demos=demos, progress=False)
    serial = evaluate(_config(tmp_path / "serial"), demos=demos, progress=False)
    assert _strip(grown.trials) == _strip(serial.trials)
    jsonl = (grown.out_dir / "trials.jsonl").read_text().splitlines()
    assert len(jsonl) == 4  # trials 0 and 1 were not run again


def test_a_trial_lost_with_its_worker_is_recorded_then_retried(cluster, tmp_path, demos):
    cluster["die"].write_text("")
    factory = "test_eval_ray:dying_env"
    try:
        broken = evaluate(
            _config(tmp_path, executor="ray"), env_factory=factory, demos=demos, progress=False
        )
    finally:
        cluster["die"].unlink()
    assert not broken.complete
    assert [e["index"] for e in broken.errors] == [2]
    assert "Error" in broken.errors[0]["error"]
    assert sorted(t["index"] for t in broken.trials) == [0, 1, 3]
    lines = records.read_jsonl(broken.out_dir / "trials.jsonl")
    assert any(r["index"] == 2 and r["error"] for r in lines)  # recorded, not lost
    fixed = evaluate(
        _config(tmp_path, executor="ray"), env_factory=factory, demos=demos, progress=False
    )
    assert fixed.complete
    serial = evaluate(_config(tmp_path / "serial"), demos=demos, progress=False)
    assert _strip(fixed.trials) == _strip(serial.trials)


def test_the_cli_runs_on_the_cluster_by_address(cluster, tmp_path, demos):
    """A separate process connects to the running instance with --address; the progress
    bar counts every finished trial."""
    out = tmp_path / "cli"
    argv = [
        sys.executable, "-m", "remobot_ros.cli", "eval", "--task", "table_uncover",
        "--env", "toy", "--trials", "3", "--demos", "8", "--out", str(out),
        "--executor", "ray", "--address", cluster["address"],
    ]  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "3/3" in done.stderr
    run = out / _config(out).run_name
    trials = records.read_jsonl(run / "trials.jsonl")
    serial = evaluate(_config(tmp_path / "serial", trials=3), demos=demos, progress=False)
    assert _strip(trials) == _strip(serial.trials)


def test_no_cluster_is_a_clear_error(cluster, monkeypatch):
    import ray

    monkeypatch.setattr(ray, "is_initialized", lambda: False)

    def refuse(**kwargs):
        raise ConnectionError("Could not find any running Ray instance")

    monkeypatch.setattr(ray, "init", refuse)
    with pytest.raises(EvaluationError, match=r"no Ray cluster at '10\.0\.0\.9:6379'.*ray start"):
        connect_ray("10.0.0.9:6379")
