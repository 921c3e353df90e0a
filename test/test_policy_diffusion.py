"""Diffusion Policy on toy frames: it trains, is seeded, caches its training, refuses bad
options, and runs (and replays) through the evaluation harness."""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np
import pytest

from remobot_ros.cli import main
from remobot_ros.encoders import get_encoder
from remobot_ros.errors import ConfigError, DatasetError, MissingDependencyError
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.runner import evaluate
from remobot_ros.eval.toy import build_demos
from remobot_ros.policies import MethodOptions, get_method
from remobot_ros.policies import diffusion as dp
from remobot_ros.policies.diffusion import DiffusionOptions, make, train, windows

pytestmark = pytest.mark.usefixtures("one_torch_thread")

#: small enough to train in seconds on the toy's few rows
SMALL = DiffusionOptions(
    width=16,
    height=12,
    epochs=30,
    batch_size=8,
    hidden=64,
    embed=16,
    train_steps=20,
    sample_steps=4,
    shift=0,
)


@pytest.fixture(scope="module")
def demos():
    encoder = get_encoder("thumbnail", width=SMALL.width, height=SMALL.height)
    return build_demos("table_uncover", encoder=encoder, n_demos=4)


@pytest.fixture(scope="module")
def trained(demos):
    return train(demos, SMALL, seed=3)


def _episode_actions(policy, demos, episode: int) -> list[int]:
    policy.reset()
    return [policy.act(f) for f in demos.features[demos.episodes == episode]]


def test_windows_repeat_the_first_frame_and_the_last_action():
    episodes = np.array([4, 4, 4, 9, 9])
    obs, act = windows(episodes, obs_horizon=2, horizon=3)
    assert obs.tolist() == [[0, 0], [0, 1], [1, 2], [3, 3], [3, 4]]
    assert act.tolist() == [[0, 1, 2], [1, 2, 2], [2, 2, 2], [3, 4, 4], [4, 4, 4]]
    with pytest.raises(DatasetError, match="contiguous"):
        windows(np.array([0, 1, 0]), obs_horizon=2, horizon=1)


def test_it_trains_and_its_loss_falls(demos, trained):
    losses = trained.losses
    assert len(losses) == SMALL.epochs
    assert all(np.isfinite(losses))
    assert np.mean(losses[-5:]) < 0.3 * np.mean(losses[:5])
    assert trained.checkpoint is None
    assert not trained.loaded
    # it has learnt the demonstrations: most of their actions, replayed in order
    policy = make(demos, SMALL, trained)
    hits = [
        a == b
        for e in np.unique(demos.episodes)
        for a, b in zip(
            _episode_actions(policy, demos, e), demos.actions[demos.episodes == e], strict=True
        )
    ]
    assert np.mean(hits) >= 0.45


def test_the_same_seed_gives_the_same_actions(demos, trained):
    again = train(demos, SMALL, seed=3)
    assert again.losses == trained.losses
    for name, value in trained.state.items():
        assert np.array_equal(value, again.state[name]), name
    first, second = make(demos, SMALL, trained), make(demos, SMALL, again)
    episode = _episode_actions(first, demos, 0)
    assert episode == _episode_actions(second, demos, 0)
    # another episode in between changes nothing: the noise follows the episode, not a count
    _episode_actions(first, demos, 1)
    assert _episode_actions(first, demos, 0) == episode
    other = train(demos, SMALL, seed=4)
    assert not np.array_equal(other.state["denoiser.0.weight"], trained.state["denoiser.0.weight"])


def test_the_sampling_noise_is_seeded_and_the_policy_pickles(demos, trained):
    import pickle

    loose = replace(SMALL, sampler="ddpm")
    policy = make(demos, loose, pickle.loads(pickle.dumps(trained)))
    frames = demos.features[demos.episodes == 2]
    runs = []
    for _ in range(2):
        policy.reset()
        runs.append([policy.act(f) for f in frames])
        runs[-1].append(policy.explain()["chunk"])
    assert runs[0] == runs[1]
    assert len(runs[0][-1]) == SMALL.horizon


def test_a_cached_checkpoint_is_loaded_without_training(demos, tmp_path, monkeypatch):
    calls = []
    real_fit = dp.fit

    def counting_fit(*args, **kwargs):
        calls.append(kwargs.get("seed"))
        return real_fit(*args, **kwargs)

    monkeypatch.setattr(dp, "fit", counting_fit)
    options = replace(SMALL, epochs=3)
    cache = tmp_path / "checkpoints"
    first = train(demos, options, seed=0, cache_dir=cache)
    assert calls == [0]
    assert not first.loaded
    assert first.checkpoint is not None
    assert "/" not in first.checkpoint
    sidecar = json.loads((cache / first.checkpoint).with_suffix(".json").read_text())
    assert sidecar["method"] == "diffusion"
    assert sidecar["version"] == dp.VERSION
    assert sidecar["train_seconds"] >= 0
    assert sidecar["provenance"]["episodes"] == [0, 1, 2, 3]

    loaded = train(demos, options, seed=0, cache_dir=cache)
    assert calls == [0]
    assert loaded.loaded
    assert loaded.describe() == first.describe()
    assert loaded.describe()["train_loss_first_last"] == [first.losses[0], first.losses[-1]]
    a, b = make(demos, options, first), make(demos, options, loaded)
    assert _episode_actions(a, demos, 1) == _episode_actions(b, demos, 1)

    train(demos, replace(options, lr=2e-3), seed=0, cache_dir=cache)  # another option
    train(demos.first(3), options, seed=0, cache_dir=cache)  # other data
    train(demos, options, seed=1, cache_dir=cache)  # another seed
    assert calls == [0, 0, 0, 1]
    assert len(list(cache.glob("diffusion-*.npz"))) == 4


@pytest.mark.parametrize(
    ("fields", "words"),
    [
        ({"lr": 0.0}, "lr must be > 0"),
        ({"lr": float("nan")}, "lr must be > 0"),
        ({"sample_steps": 50, "train_steps": 20}, r"sample_steps \(50\) must be at most"),
        ({"sampler": "euler"}, "euler"),
        ({"width": 4}, "width"),
        ({"obs_horizon": 0}, "obs_horizon"),
        ({"horizon": 0}, "horizon"),
        ({"epochs": 0}, "epochs"),
    ],
)
def test_bad_options_are_refused(fields, words):
    with pytest.raises(ConfigError, match=words):
        DiffusionOptions(**fields)


def test_frames_of_another_size_are_refused(demos, trained):
    with pytest.raises(
        DatasetError, match=r"32x24 thumbnails \(2304 values a frame\), got rows of shape \(576,\)"
    ):
        train(demos, replace(SMALL, width=32, height=24))
    policy = make(demos, SMALL, trained)
    policy.reset()
    with pytest.raises(DatasetError, match=r"576 values\), got shape \(10,\)"):
        policy.act(np.zeros(10, np.float32))
    with pytest.raises(ConfigError, match="only after train"):
        make(demos, SMALL, None)


def test_registered_as_a_method_observing_frames():
    spec = get_method("diffusion")
    assert spec.title == "Diffusion Policy"
    assert spec.trains
    assert spec.encoder(SMALL, "dinov2-small").create().id == "thumbnail-16x12"


def test_an_evaluation_on_the_toy_and_its_replay(tmp_path, monkeypatch):
    calls = []
    real_fit = dp.fit
    monkeypatch.setattr(dp, "fit", lambda *a, **kw: calls.append(1) or real_fit(*a, **kw))
    config = EvalConfig(
        task="table_uncover",
        method="diffusion",
        env="toy",
        trials=2,
        demos=4,
        out=str(tmp_path),
        options=MethodOptions(diffusion=SMALL),
    )
    run = evaluate(config, progress=False)
    assert not run.errors
    assert len(run.trials) == 2
    assert calls == [1]
    header = json.loads((run.out_dir / "run.json").read_text())
    assert header["encoder_id"] == "thumbnail-16x12"
    policy = header["policy"]
    assert policy["method"] == "diffusion"
    assert (tmp_path / "checkpoints" / policy["checkpoint"]).is_file()
    assert len(policy["train_loss_first_last"]) == 2
    # resuming the same run loads the checkpoint: the recorded policy is the same
    again = evaluate(config, progress=False)
    assert again.header["policy"] == header["policy"]
    out = tmp_path / "replay"
    assert main(["eval", "replay", str(run.out_dir), "--trial", "0", "--out", str(out)]) == 0
    replayed = json.loads((out / "replay.json").read_text())
    recorded = next(t for t in run.trials if t["index"] == 0)
    assert replayed["reproduced"] is True
    assert replayed["replayed"]["actions"] == recorded["actions"]
    assert [d["action"] for d in replayed["decisions"]] == recorded["actions"]
    # neither the resumed run nor the replay trained again
    assert calls == [1]
    assert len(list((tmp_path / "checkpoints").glob("diffusion-*.npz"))) == 1


def test_without_diffusers_the_error_names_the_extra(demos, monkeypatch):
    monkeypatch.setitem(sys.modules, "diffusers", None)  # an import of it fails
    with pytest.raises(MissingDependencyError, match=r"remobot_ros\[diffusion\]"):
        train(demos, SMALL)
