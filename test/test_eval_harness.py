"""The harness on the toy world: methods, serial = parallel, resume, errors, seeds."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from leaky_env_support import MADE_HERE, fresh_leaky_env, leaky_env

from remobot_ros.encoders import get_encoder
from remobot_ros.errors import ConfigError, DatasetError, EvaluationError
from remobot_ros.eval import records
from remobot_ros.eval.config import EVAL_SEED_BASE, EvalConfig, eval_seed
from remobot_ros.eval.episodes import (
    fresh_process_per_trial,
    fresh_process_preload,
    needs_fresh_process,
)
from remobot_ros.eval.runner import evaluate, load_demos, run_episode, smoke
from remobot_ros.eval.toy import ToyEnv, build_demos
from remobot_ros.policies import FEATURES, MethodOptions, get_method, method_names
from remobot_ros.tasks import TASKS

CALLS: list[int] = []


def counting_env(task, variation="default"):
    """A toy env factory that records every env it makes (serial runs only)."""
    CALLS.append(1)
    return ToyEnv(task, variation=variation)


def failing_env(task, variation="default"):
    """Fails for the trial with env seed 1001 by refusing to reset."""
    env = ToyEnv(task, variation=variation)
    original = env.reset

    def reset(*, seed=None):
        if seed == 1001 and not records_ok():
            raise RuntimeError("simulated crash at seed 1001")
        return original(seed=seed)

    env.reset = reset
    return env


FAIL = {"on": True}


def dying_env(task, variation="default"):
    """Kills its worker process at env seed 1002 while REMOBOT_TEST_DIE is set."""
    env = ToyEnv(task, variation=variation)
    original = env.reset

    def reset(*, seed=None):
        if seed == 1002 and os.environ.get("REMOBOT_TEST_DIE"):
            os._exit(3)
        return original(seed=seed)

    env.reset = reset
    return env


def records_ok() -> bool:
    return not FAIL["on"]


@pytest.fixture(scope="module")
def demos():
    return build_demos("table_uncover", encoder=get_encoder("thumbnail"), n_demos=8)


def _config(tmp_path, **kw) -> EvalConfig:
    base = {"task": "table_uncover", "env": "toy", "trials": 4, "demos": 8, "out": str(tmp_path)}
    return EvalConfig(**{**base, **kw})


def _strip(trials):
    return sorted(
        ({k: v for k, v in t.items() if k != "wall_s"} for t in trials), key=lambda t: t["index"]
    )


@pytest.mark.parametrize("method", method_names())
def test_every_method_runs_on_the_toy(tmp_path, demos, method):
    # a method that sees through an encoder of its own (frames, a trained one) loads its
    # demonstrations through it; the others get the thumbnail features made once here
    features = get_method(method).observes == FEATURES
    options = MethodOptions(vinn_byol={"epochs": 2})  # BYOL trains on the toy's frames
    config = _config(tmp_path, method=method, trials=2, options=options)
    run = evaluate(config, demos=demos if features else None, progress=False)
    assert run.complete
    assert len(run.trials) == 2
    result = records.read_json(run.out_dir / "result.json")
    assert result["config"]["method"] == method
    assert result["demonstrations"]["encoder_id"] == result["encoder_id"]
    if features:
        assert result["encoder_id"] == "thumbnail-32x24"
    assert result["demonstrations"]["episodes"] == list(range(8))
    for t in result["trials"]:
        assert set(t["stages"]) == set(TASKS["table_uncover"].stages)
        assert t["steps"] == len(t["actions"]) <= TASKS["table_uncover"].max_steps
        assert t["seed"] == eval_seed(0, t["index"])
    assert (run.out_dir / "table.md").read_text().startswith("| Table Uncover |")


def test_history_matters_on_the_toy(tmp_path, demos):
    """ReMoBot gets past the invisible grasp; state-only retrieval repeats it."""
    full = evaluate(_config(tmp_path, method="remobot", trials=6), demos=demos, progress=False)
    state = evaluate(_config(tmp_path, method="state_only", trials=6), demos=demos, progress=False)
    assert sum(t["success"] for t in full.trials) >= 3
    assert sum(t["success"] for t in state.trials) == 0
    assert any(t["stages"]["grasp"] for t in state.trials)


def test_parallel_equals_serial(tmp_path, demos):
    for method in ("remobot", "bc"):
        serial = evaluate(_config(tmp_path / "s", method=method), demos=demos, progress=False)
        parallel = evaluate(
            _config(tmp_path / "p", method=method, workers=2), demos=demos, progress=False
        )
        assert _strip(serial.trials) == _strip(parallel.trials)
        assert len(parallel.trials) == 4


def test_a_factory_marked_fresh_process_gets_a_process_per_trial(tmp_path, demos):
    """Episodes that leak state within a process: unmarked, a serial run's later trials
    are not the trials of their seeds; marked, every trial runs in a process of its own
    and equals the plain toy's, serial or parallel."""
    plain = _strip(
        evaluate(_config(tmp_path / "plain", method="remobot"), demos=demos, progress=False).trials
    )
    assert sum(t["success"] for t in plain) >= 2
    MADE_HERE.clear()
    leaked = evaluate(
        _config(tmp_path / "leaked", method="remobot"),
        env_factory=leaky_env,
        demos=demos,
        progress=False,
    )
    assert _strip(leaked.trials)[0] == plain[0]
    assert _strip(leaked.trials)[1:] != plain[1:]  # the leak shows
    for workers in (1, 2):
        MADE_HERE.clear()
        fresh = evaluate(
            _config(tmp_path / f"fresh{workers}", method="remobot", workers=workers),
            env_factory=fresh_leaky_env,
            demos=demos,
            progress=False,
        )
        assert _strip(fresh.trials) == plain
        assert MADE_HERE == []  # nothing ran in this process


_PRELOAD_CHILD = """
import os, sys
import leaky_env_support
from remobot_ros.encoders import get_encoder
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.runner import evaluate
from remobot_ros.eval.toy import build_demos

demos = build_demos("table_uncover", encoder=get_encoder("thumbnail"), n_demos=8)
config = EvalConfig(task="table_uncover", env="toy", trials=4, demos=8, workers=2, out=sys.argv[1])
run = evaluate(config, env_factory=getattr(leaky_env_support, sys.argv[2]), demos=demos,
               progress=False)
print(f"evaluation in process {os.getpid()}: {len(run.trials)} trials", flush=True)
"""


@pytest.mark.parametrize(
    ("factory", "imports"), [("fresh_probed_env", 1), ("fresh_unprobed_env", 4)]
)
def test_the_fork_server_imports_a_factorys_preload_once(tmp_path, factory, imports):
    """``preload``: the fork server imports the module once, before it forks the trials'
    processes, which find it imported (the simulator's pybullet: its banner prints once a
    run, not once a trial). Without it each of the 4 trial processes imports it. A child
    interpreter, so that its fork server starts with this factory's preload."""
    here = str(Path(__file__).resolve().parent)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")])),
    }
    done = subprocess.run(
        [sys.executable, "-c", _PRELOAD_CHILD, str(tmp_path), factory],
        capture_output=True, text=True, env=env, timeout=600, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    announced = [line for line in done.stdout.splitlines() if line.startswith("preload probe")]
    assert len(announced) == imports, done.stdout
    assert "4 trials" in done.stdout
    evaluator = done.stdout.split("evaluation in process ")[1].split(":")[0]
    assert all(not line.endswith(f" {evaluator}") for line in announced)  # not the main one


def test_fresh_process_preload_names_modules():
    assert fresh_process_preload("sim_bridge.env:make_env") == ("pybullet",)
    assert fresh_process_preload(fresh_leaky_env) == ()
    assert fresh_process_preload(leaky_env) == ()
    for bad in ("pybullet", (".relative",), ("",), (3,)):
        with pytest.raises(TypeError, match="fresh_process_per_trial"):
            fresh_process_per_trial(preload=bad)  # type: ignore[arg-type]


def test_the_simulator_is_marked_fresh_process_and_the_toy_is_not():
    from remobot_ros.eval.runner import env_factory_spec

    assert needs_fresh_process(env_factory_spec(EvalConfig(task="curtain_open")))
    assert not needs_fresh_process(env_factory_spec(EvalConfig(task="curtain_open", env="toy")))
    assert not needs_fresh_process(leaky_env)


def test_resume_after_a_torn_line(tmp_path, demos):
    config = _config(tmp_path, method="state_only")
    first = evaluate(config, env_factory=counting_env, demos=demos, progress=False)
    jsonl = first.out_dir / "trials.jsonl"
    lines = jsonl.read_text().splitlines(keepends=True)
    jsonl.write_text("".join(lines[:2]) + lines[2][: len(lines[2]) // 2])  # crash mid-write
    (first.out_dir / "result.json").unlink()
    CALLS.clear()
    again = evaluate(config, env_factory=counting_env, demos=demos, progress=False)
    assert len(CALLS) == 2  # only the two unfinished trials ran
    assert _strip(again.trials) == _strip(first.trials)
    assert len(jsonl.read_text().splitlines()) == 4
    assert all(json.loads(line) for line in jsonl.read_text().splitlines())
    CALLS.clear()
    evaluate(config, env_factory=counting_env, demos=demos, progress=False)
    assert CALLS == []  # nothing left to do


def test_resume_refuses_another_configuration(tmp_path, demos):
    evaluate(_config(tmp_path, method="vinn", trials=1), demos=demos, progress=False)
    with pytest.raises(ConfigError, match="vinn_k"):
        evaluate(_config(tmp_path, method="vinn", trials=1, vinn_k=3), demos=demos, progress=False)


def test_failed_trials_are_recorded_and_retried(tmp_path, demos):
    config = _config(tmp_path, method="vinn", trials=3)
    FAIL["on"] = True
    run = evaluate(config, env_factory=failing_env, demos=demos, progress=False)
    assert len(run.errors) == 1
    assert "simulated crash" in run.errors[0]["error"]
    assert not run.complete
    assert not records.read_json(run.out_dir / "result.json")["complete"]
    FAIL["on"] = False
    again = evaluate(config, env_factory=failing_env, demos=demos, progress=False)
    assert again.complete
    assert sorted(t["index"] for t in again.trials) == [0, 1, 2]


def test_run_episode_stops_at_the_step_limit(demos):
    class Idle:
        def reset(self):
            pass

        def act(self, feature):
            return "arm_up"  # does nothing in the toy world

    env = ToyEnv("gap_cover", max_steps=500)
    out = run_episode(
        env,
        Idle(),
        get_encoder("thumbnail"),
        seed=1000,
        max_steps=7,
        stages=TASKS["gap_cover"].stages,
    )
    assert out["steps"] == 7
    assert out["truncated"]
    assert not out["success"]
    assert out["actions"] == ["arm_up"] * 7


def test_seed_scheme_and_overlap(tmp_path, demos):
    assert eval_seed(0, 0) == EVAL_SEED_BASE
    assert eval_seed(1, 3) == 2 * EVAL_SEED_BASE + 3
    assert set(_config(tmp_path).seeds()).isdisjoint(range(EVAL_SEED_BASE))
    bad = demos.__class__(
        **{**demos.__dict__, "provenance": {"episode_seeds": {str(e): 1000 + e for e in range(8)}}}
    )
    with pytest.raises(DatasetError, match="also demonstration seeds"):
        evaluate(_config(tmp_path, method="vinn"), demos=bad, progress=False)


def test_config_validation():
    with pytest.raises(ConfigError, match="unknown method"):
        EvalConfig(method="act_transformer")
    with pytest.raises(ConfigError, match="trials"):
        EvalConfig(trials=0)
    with pytest.raises(ConfigError, match="unknown task"):
        EvalConfig(task="fold")
    with pytest.raises(ConfigError, match="unknown env"):
        EvalConfig(env="gazebo")


def test_demo_selection_is_first_by_seed(tmp_path):
    config = _config(tmp_path, demos=3)
    picked = load_demos(config)
    assert picked.episode_ids == [0, 1, 2]
    assert picked.provenance["episodes_used"] == [0, 1, 2]
    with pytest.raises(DatasetError, match="holds 3"):
        picked.first(4)


def test_smoke_function(tmp_path):
    run = smoke(task="curtain_open", method="state_only", env="toy", out=str(tmp_path), demos=4)
    assert len(run.trials) == 2


def test_a_dead_worker_stops_the_run_and_the_rerun_resumes(tmp_path, demos, monkeypatch):
    config = _config(tmp_path, method="vinn", trials=4, workers=2)
    monkeypatch.setenv("REMOBOT_TEST_DIE", "1")
    with pytest.raises(EvaluationError, match="rerun the same command"):
        evaluate(config, env_factory=dying_env, demos=demos, progress=False)
    jsonl = tmp_path / config.run_name / "trials.jsonl"
    saved = {t["index"] for t in records.read_jsonl(jsonl)}
    assert 2 not in saved
    monkeypatch.delenv("REMOBOT_TEST_DIE")
    again = evaluate(config, env_factory=dying_env, demos=demos, progress=False)
    assert again.complete
    assert sorted(t["index"] for t in again.trials) == [0, 1, 2, 3]


def test_resume_refuses_other_demonstrations(tmp_path, demos):
    from dataclasses import replace

    def with_bag(digest):
        bags = [{"name": "ep0", "sha256": digest}]
        return replace(demos, provenance={**demos.provenance, "bags": bags})

    config = _config(tmp_path, method="state_only", trials=1)
    evaluate(config, demos=with_bag("aa"), progress=False)
    evaluate(replace(config, bags="/elsewhere"), demos=with_bag("aa"), progress=False)  # moved
    with pytest.raises(ConfigError, match="demonstrations differ"):
        evaluate(config, demos=with_bag("bb"), progress=False)


def test_a_finished_run_is_not_rewritten_on_resume(tmp_path, demos, monkeypatch):
    """Rerunning a finished run keeps the summary (and git commit) of the session that ran it."""
    config = _config(tmp_path, method="remobot", trials=2)
    first = evaluate(config, demos=demos, progress=False)
    before = (first.out_dir / "result.json").read_bytes()
    monkeypatch.setattr(records, "git_commit", lambda *a, **k: {"commit": "f" * 40, "dirty": False})
    again = evaluate(config, demos=demos, progress=False)
    assert (first.out_dir / "result.json").read_bytes() == before
    assert _strip(again.trials) == _strip(first.trials)


def test_a_resumed_run_records_where_it_started(tmp_path, demos, monkeypatch):
    config = _config(tmp_path, method="remobot", trials=3)
    monkeypatch.setattr(records, "git_commit", lambda *a, **k: {"commit": "a" * 40, "dirty": False})
    first = evaluate(config, demos=demos, progress=False)
    jsonl = first.out_dir / "trials.jsonl"
    jsonl.write_text("".join(jsonl.read_text().splitlines(keepends=True)[:1]))
    monkeypatch.setattr(records, "git_commit", lambda *a, **k: {"commit": "b" * 40, "dirty": False})
    evaluate(config, demos=demos, progress=False)
    result = records.read_json(first.out_dir / "result.json")
    assert result["git"]["commit"] == "b" * 40
    assert result["git_started"]["commit"] == "a" * 40
    assert len(result["trials"]) == 3


def test_git_dirty_ignores_results_and_prose(tmp_path):
    import subprocess

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "r.json").write_text("{}")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "notes.md").write_text("a\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@example.invalid", "commit", "-q", "-m", "c")
    assert records.git_commit(tmp_path)["dirty"] is False
    (tmp_path / "results" / "r.json").write_text('{"a": 1}')
    (tmp_path / "notes.md").write_text("b\n")
    (tmp_path / "untracked.py").write_text("")
    assert records.git_commit(tmp_path)["dirty"] is False
    (tmp_path / "code.py").write_text("x = 2\n")
    assert records.git_commit(tmp_path)["dirty"] is True


def test_a_run_grows_by_its_trial_count_and_never_shrinks(tmp_path, demos):
    """Trial i has the same seed whatever --trials says: 2 then 4 equals 4 at once."""
    CALLS.clear()
    small = evaluate(
        _config(tmp_path / "g", method="remobot", trials=2),
        env_factory=counting_env,
        demos=demos,
        progress=False,
    )
    assert len(CALLS) == 2
    grown = evaluate(
        _config(tmp_path / "g", method="remobot", trials=4),
        env_factory=counting_env,
        demos=demos,
        progress=False,
    )
    assert len(CALLS) == 4  # only trials 2 and 3 ran
    fresh = evaluate(_config(tmp_path / "f", method="remobot"), demos=demos, progress=False)
    assert _strip(grown.trials) == _strip(fresh.trials)
    assert _strip(small.trials) == _strip(fresh.trials)[:2]
    CALLS.clear()
    before = (grown.out_dir / "result.json").read_bytes()
    again = evaluate(  # fewer trials than the run has: nothing runs, nothing changes
        _config(tmp_path / "g", method="remobot", trials=3),
        env_factory=counting_env,
        demos=demos,
        progress=False,
    )
    assert CALLS == []
    assert (grown.out_dir / "result.json").read_bytes() == before
    assert [t["index"] for t in _strip(again.trials)] == [0, 1, 2, 3]
    assert again.complete
