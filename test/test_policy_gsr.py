"""GSR: its graph values against a brute-force reference, the relabelling, training,
determinism, cache, options, and a toy evaluation through the harness with its replay."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from remobot_ros.cli import main
from remobot_ros.encoders import get_encoder
from remobot_ros.errors import ConfigError, DatasetError
from remobot_ros.eval.toy import build_demos
from remobot_ros.policies import get_method, gsr
from remobot_ros.policies.gsr import GOAL, GsrOptions

SMALL = {"hidden": 16, "epochs": 30, "lr": 3e-3}


def reference_steps(successor, linked) -> list[float]:
    """Steps to the goal by value iteration to a fixed point (inf: unreachable)."""
    n = len(successor)
    d = [float("inf")] * n
    for _ in range(n + 1):
        for i in range(n):
            for j in [i, *linked[i]]:
                t = successor[j]
                d[i] = min(d[i], 1 + (0 if t == GOAL else d[t]))
    return d


@pytest.fixture(scope="module")
def demos():
    encoder = get_encoder("thumbnail", width=8, height=6)
    return build_demos("table_uncover", encoder=encoder, n_demos=4)


def _play(trained, features) -> list[int]:
    policy = gsr.make(None, None, trained)
    policy.reset()
    return [policy.act(f) for f in features]


def test_a_hand_built_graph():
    # episode 7: rows 0..3 at 0, 10, 20, 30; episode 9: rows 4, 5 at 10.1, 40.
    # one step is 10 (the median), link_scale 0.5: only rows 1 and 4 (0.1 apart) link
    features = np.array([[0.0], [10.0], [20.0], [30.0], [10.1], [40.0]], np.float32)
    episodes = np.array([7, 7, 7, 7, 9, 9])
    actions = np.array([1, 2, 3, 4, 5, 6])
    successor = gsr.successors(episodes)
    assert successor.tolist() == [1, 2, 3, GOAL, 5, GOAL]
    graph = gsr.relabel(features, actions, episodes, GsrOptions(link_scale=0.5, gamma=0.5))
    assert graph.threshold == pytest.approx(5.0)
    assert graph.links == 1
    # row 1 reaches the goal in 2 by taking row 4's transition (to row 5, the goal next)
    assert graph.steps.tolist() == [3, 2, 2, 1, 2, 1]
    assert graph.source.tolist() == [0, 4, 2, 3, 4, 5]
    assert graph.actions.tolist() == [1, 5, 3, 4, 5, 6]
    assert graph.values.tolist() == [0.125, 0.25, 0.25, 0.5, 0.25, 0.5]
    # no links (link_scale 0): every row keeps its action, steps count down its episode
    plain = gsr.relabel(features, actions, episodes, GsrOptions(link_scale=0.0))
    assert plain.links == 0
    assert plain.steps.tolist() == [4, 3, 2, 1, 2, 1]
    assert plain.actions.tolist() == actions.tolist()


@pytest.mark.parametrize("seed", range(40))
def test_graph_search_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(1, 6, size=rng.integers(1, 5))
    episodes = np.repeat(np.arange(len(lengths)), lengths)
    n = len(episodes)
    pairs = {tuple(sorted(p)) for p in rng.integers(0, n, size=(rng.integers(0, 2 * n + 1), 2))}
    linked = [[] for _ in range(n)]
    for i, j in pairs:
        if i != j:
            linked[i].append(j)
            linked[j].append(i)
    linked = [np.array(sorted(x), dtype=np.int64) for x in linked]
    successor = gsr.successors(episodes)
    d = gsr.steps_to_goal(successor, linked)
    assert d.tolist() == reference_steps(successor.tolist(), [x.tolist() for x in linked])
    dist = rng.random((n, n))
    chosen = gsr.best_behaviour(successor, linked, d, (dist + dist.T) / 2)
    for i, j in enumerate(chosen):
        assert j == i or j in linked[i]
        t = successor[j]
        assert (0 if t == GOAL else d[t]) == d[i] - 1  # the best successor, one step nearer


def test_links_are_the_nearest_within_the_threshold_and_symmetric():
    x = np.array([[0.0], [1.0], [1.5], [9.0]])
    dist = np.abs(x - x.T)
    linked = gsr.links(dist, neighbours=1, threshold=1.0)
    # 0's nearest is 1 (1.0 <= 1), 1's and 2's nearest are each other, 3's is too far
    assert [x.tolist() for x in linked] == [[1], [0, 2], [1], []]
    assert [x.tolist() for x in gsr.links(dist, neighbours=0, threshold=10.0)] == [[]] * 4


def test_it_trains_and_its_loss_falls(demos):
    trained = gsr.train(demos, GsrOptions(**SMALL), seed=0)
    first, last = trained.describe()["train_loss_first_last"]
    assert last < 0.2 * first
    played = _play(trained, demos.features)
    assert np.mean(np.array(played) == trained.relabelled) >= 0.9
    assert trained.links > 0


def test_the_same_seed_gives_the_same_actions_and_it_pickles(demos):
    options = GsrOptions(**{**SMALL, "epochs": 5})
    a, b = gsr.train(demos, options, seed=2), gsr.train(demos, options, seed=2)
    c = gsr.train(demos, options, seed=3)
    assert np.array_equal(a.policy.w1, b.policy.w1)
    assert not np.array_equal(a.policy.w1, c.policy.w1)
    features = demos.features[demos.episodes == 1]
    assert _play(a, features) == _play(b, features)
    assert _play(pickle.loads(pickle.dumps(a)), features) == _play(a, features)


def test_a_cached_checkpoint_is_loaded_not_retrained(demos, tmp_path, monkeypatch):
    options = GsrOptions(**SMALL)
    first = gsr.train(demos, options, seed=0, cache_dir=tmp_path)
    assert not first.loaded
    sidecar = json.loads((tmp_path / first.checkpoint).with_suffix(".json").read_text())
    assert sidecar["method"] == "gsr"
    assert sidecar["options"]["epochs"] == SMALL["epochs"]

    def no_fit(*args, **kwargs):
        raise AssertionError("trained again instead of loading the checkpoint")

    monkeypatch.setattr(gsr, "fit", no_fit)
    again = gsr.train(demos, options, seed=0, cache_dir=tmp_path)
    assert again.loaded
    assert again.describe() == first.describe()
    assert np.array_equal(again.relabelled, first.relabelled)
    assert _play(again, demos.features) == _play(first, demos.features)
    for changed in (
        lambda: gsr.train(
            demos, GsrOptions(**{**SMALL, "link_scale": 1.0}), seed=0, cache_dir=tmp_path
        ),
        lambda: gsr.train(demos.first(3), options, seed=0, cache_dir=tmp_path),
    ):
        with pytest.raises(AssertionError, match="trained again"):
            changed()


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"link_scale": -0.1}, r"link_scale must be >= 0, got -0.1"),
        ({"gamma": 0.0}, r"gamma must be in \(0, 1\], got 0.0"),
        ({"gamma": 1.5}, r"gamma must be in \(0, 1\], got 1.5"),
        ({"lr": float("nan")}, r"lr must be > 0, got nan"),
        ({"neighbours": -1}, r"neighbours must be >= 0"),
        ({"hidden": 0}, r"hidden must be >= 1"),
    ],
)
def test_bad_options_are_refused(fields, message):
    with pytest.raises(ConfigError, match=message):
        GsrOptions(**fields)


def test_bad_data_is_refused(demos):
    with pytest.raises(DatasetError, match=r"\(N,\) episodes"):
        gsr.fit(demos.features, demos.actions, demos.episodes[:-1], GsrOptions())


def test_registered_and_evaluated_on_the_toy_then_replayed(tmp_path, capsys):
    spec = get_method("gsr")
    assert spec.title == "GSR"
    assert spec.trains
    out = tmp_path / "run"
    argv = ["eval", "--env", "toy", "--method", "gsr", "--trials", "2", "--demos", "4"]
    assert main([*argv, "--gsr.epochs", "20", "--gsr.hidden", "16", "--out", str(out)]) == 0
    (run,) = {p.parent for p in out.rglob("run.json")}
    policy = json.loads((run / "run.json").read_text())["policy"]
    assert policy["method"] == "gsr"
    assert policy["options"]["epochs"] == 20
    assert [p.name for p in out.rglob(policy["checkpoint"])] == [policy["checkpoint"]]
    trials = [json.loads(line) for line in (run / "trials.jsonl").read_text().splitlines()]
    assert len(trials) == 2
    capsys.readouterr()
    assert main(["eval", "replay", str(run), "--trial", "0", "--out", str(tmp_path / "r")]) == 0
    replayed = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert replayed["reproduced"] is True
    recorded = next(t for t in trials if t["index"] == 0)
    assert replayed["recorded"]["actions"] == recorded["actions"]
