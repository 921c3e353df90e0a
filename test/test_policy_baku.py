"""BAKU on toy demonstrations: its windows, training, determinism, cache, options, and a
toy evaluation through the harness with its replay."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from remobot_ros.cli import main
from remobot_ros.encoders import get_encoder
from remobot_ros.errors import ConfigError, DatasetError
from remobot_ros.eval.toy import build_demos
from remobot_ros.policies import baku, get_method
from remobot_ros.policies.baku import BakuOptions, chunk_windows

SMALL = {"width": 32, "layers": 1, "heads": 2, "epochs": 40, "lr": 3e-3, "dropout": 0.0}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def demos():
    return build_demos(
        "table_uncover", encoder=get_encoder("thumbnail", width=8, height=6), n_demos=4
    )


def _episode(demos, e):
    return demos.features[demos.episodes == e]


def _play(trained, features) -> list[int]:
    policy = baku.make(None, trained.options, trained)
    policy.reset()
    return [policy.act(f) for f in features]


def test_windows_pad_with_the_first_row_and_mask_past_the_end():
    episodes = np.array([7, 7, 7, 9, 9])
    inputs, real, targets, valid = chunk_windows(episodes, 3)
    # brute force: row r's position p is time s = r - 2 + p of its episode
    starts, ends = {7: 0, 9: 3}, {7: 2, 9: 4}
    for r, e in enumerate(episodes):
        for p in range(3):
            s = r - 2 + p
            assert real[r, p] == (s >= starts[e])
            assert inputs[r, p] == max(s, starts[e])
            for c in range(3):
                assert valid[r, p, c] == (s >= starts[e] and s + c <= ends[e])
                if valid[r, p, c]:
                    assert targets[r, p, c] == s + c
    assert inputs[3].tolist() == [3, 3, 3]  # the second episode's first row, padded


def test_it_trains_and_its_loss_falls(demos):
    trained = baku.train(demos, BakuOptions(**SMALL), seed=0)
    first, last = trained.describe()["train_loss_first_last"]
    assert len(trained.losses) == SMALL["epochs"]
    assert last < 0.3 * first
    # it learned the demonstrations: most of an episode's actions come back
    played = _play(trained, _episode(demos, 0))
    expert = demos.actions[demos.episodes == 0].tolist()
    assert np.mean(np.array(played) == np.array(expert)) >= 0.7


def test_the_same_seed_gives_the_same_actions_and_it_pickles(demos):
    options = BakuOptions(**{**SMALL, "epochs": 8, "dropout": 0.1})
    a = baku.train(demos, options, seed=3)
    b = baku.train(demos, options, seed=3)
    c = baku.train(demos, options, seed=4)
    assert a.losses == b.losses
    assert all(np.array_equal(a.weights[k], b.weights[k]) for k in a.weights)
    assert not all(np.array_equal(a.weights[k], c.weights[k]) for k in a.weights)
    features = _episode(demos, 1)
    assert _play(a, features) == _play(b, features)
    shipped = pickle.loads(pickle.dumps(a))
    assert _play(shipped, features) == _play(a, features)


def test_reset_forgets_the_history(demos):
    trained = baku.train(demos, BakuOptions(**{**SMALL, "epochs": 10}), seed=0)
    policy = baku.make(None, trained.options, trained)
    policy.reset()
    for f in _episode(demos, 0):
        policy.act(f)
    assert len(policy.history) == trained.options.history
    policy.reset()
    assert policy.history == []
    features = _episode(demos, 2)
    assert [policy.act(f) for f in features] == _play(trained, features)
    assert policy.explain()["window"] == trained.options.history
    assert len(policy.explain()["chunk"]) == trained.options.history


def test_a_cached_checkpoint_is_loaded_not_retrained(demos, tmp_path, monkeypatch):
    options = BakuOptions(**{**SMALL, "epochs": 6})
    first = baku.train(demos, options, seed=0, cache_dir=tmp_path)
    assert not first.loaded
    assert first.checkpoint is not None
    assert "/" not in first.checkpoint
    sidecar = json.loads((tmp_path / first.checkpoint).with_suffix(".json").read_text())
    assert sidecar["method"] == "baku"
    assert sidecar["version"] == baku.VERSION
    assert sidecar["train_seconds"] >= 0

    def no_fit(*args, **kwargs):
        raise AssertionError("trained again instead of loading the checkpoint")

    monkeypatch.setattr(baku, "fit", no_fit)
    again = baku.train(demos, options, seed=0, cache_dir=tmp_path)
    assert again.loaded
    assert again.describe() == first.describe()
    features = _episode(demos, 3)
    assert _play(again, features) == _play(first, features)
    # another option, seed or data is another key: fit is called (and refuses here)
    for changed in (
        lambda: baku.train(
            demos, BakuOptions(**{**SMALL, "epochs": 7}), seed=0, cache_dir=tmp_path
        ),
        lambda: baku.train(demos, options, seed=1, cache_dir=tmp_path),
        lambda: baku.train(demos.first(3), options, seed=0, cache_dir=tmp_path),
    ):
        with pytest.raises(AssertionError, match="trained again"):
            changed()


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"width": 30, "heads": 4}, r"width must be a multiple of heads, got width=30 heads=4"),
        ({"dropout": 1.0}, r"dropout must be in \[0, 1\), got 1.0"),
        ({"lr": 0.0}, r"lr must be > 0, got 0.0"),
        ({"weight_decay": -1.0}, r"weight_decay must be >= 0, got -1.0"),
        ({"epochs": 0}, r"epochs must be >= 1"),
        ({"history": 0}, r"history must be >= 1"),
    ],
)
def test_bad_options_are_refused(fields, message):
    with pytest.raises(ConfigError, match=message):
        BakuOptions(**fields)


def test_bad_data_is_refused(demos):
    options = BakuOptions(**{**SMALL, "epochs": 1})
    with pytest.raises(DatasetError, match="action ids must be in"):
        baku.fit(demos.features, demos.actions + 100, demos.episodes, options)
    with pytest.raises(DatasetError, match=r"\(N, D\) features"):
        baku.fit(demos.features[:, 0], demos.actions, demos.episodes, options)
    trained = baku.train(demos, options, seed=0)
    with pytest.raises(DatasetError, match="feature must have"):
        baku.make(None, options, trained).act(np.zeros(3))


def test_registered_and_evaluated_on_the_toy_then_replayed(tmp_path, capsys):
    spec = get_method("baku")
    assert spec.title == "BAKU"
    assert spec.trains
    out = tmp_path / "run"
    flags = ["--baku.width", "32", "--baku.layers", "1", "--baku.heads", "2", "--baku.epochs", "20"]
    argv = ["eval", "--env", "toy", "--method", "baku", "--trials", "2", "--demos", "4"]
    assert main([*argv, *flags, "--out", str(out)]) == 0
    (run,) = {p.parent for p in out.rglob("run.json")}
    header = json.loads((run / "run.json").read_text())
    policy = header["policy"]
    assert policy["method"] == "baku"
    assert policy["options"]["epochs"] == 20
    assert "/" not in policy["checkpoint"]
    assert [p.name for p in out.rglob(policy["checkpoint"])] == [policy["checkpoint"]]
    assert len(policy["train_loss_first_last"]) == 2
    trials = [json.loads(line) for line in (run / "trials.jsonl").read_text().splitlines()]
    assert len(trials) == 2
    capsys.readouterr()
    checkpoint = next(out.rglob(policy["checkpoint"]))
    mtime = checkpoint.stat().st_mtime_ns
    assert main(["eval", "replay", str(run), "--trial", "0", "--out", str(tmp_path / "r")]) == 0
    replayed = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert replayed["reproduced"] is True
    assert replayed["same_policy"] is True
    recorded = next(t for t in trials if t["index"] == 0)
    assert replayed["recorded"]["actions"] == recorded["actions"]
    # the replay loaded the run's checkpoint: no second copy, the file untouched
    assert [p.name for p in out.rglob(policy["checkpoint"])] == [policy["checkpoint"]]
    assert checkpoint.stat().st_mtime_ns == mtime
    assert not (run / "checkpoints").exists()
    # a run whose recorded training is not the one the replay has: said, not hidden
    header["policy"]["train_loss_first_last"] = [9.0, 9.0]
    (run / "run.json").write_text(json.dumps(header))
    assert main(["eval", "replay", str(run), "--trial", "0", "--out", str(tmp_path / "r2")]) == 0
    assert json.loads((tmp_path / "r2" / "replay.json").read_text())["same_policy"] is False
    assert "trained again and its training differs" in capsys.readouterr().err


def test_the_policy_node_trains_once_then_loads_from_its_cache(demos, tmp_path, monkeypatch):
    """The node's policy (``make_policy``) keeps BAKU's checkpoint in its cache folder: a
    restart acts with the same weights without training again."""
    from remobot_ros.nodes.policy_loop import PolicyNodeConfig
    from remobot_ros.nodes.policy_node import make_policy
    from remobot_ros.policies import MethodOptions

    options = MethodOptions(baku={**SMALL, "epochs": 4})
    config = PolicyNodeConfig(method="baku", options=options, cache_dir=str(tmp_path))
    dataset = demos.to_retrieval()
    first = make_policy(dataset, config)
    (checkpoint,) = (tmp_path / "checkpoints").glob("baku-*.npz")
    monkeypatch.setattr(baku, "fit", lambda *a, **k: pytest.fail("trained again"))
    again = make_policy(dataset, config)
    features = _episode(demos, demos.episode_ids[0])
    assert _play_policy(first, features) == _play_policy(again, features)
    assert list((tmp_path / "checkpoints").glob("baku-*.npz")) == [checkpoint]


def _play_policy(policy, features) -> list[int]:
    policy.reset()
    return [policy.act(f) for f in features]
