"""VINN with BYOL (``vinn_byol``) and the ``byol`` encoder, on tiny toy data: BYOL trains
(its loss falls), is seeded, is cached (a second preparation loads it; another option or
other frames train again), refuses bad options; the method runs through the harness and
its trial replays; ``--encoder byol`` trains the encoder for any method."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from remobot_ros.cli import main
from remobot_ros.encoders import byol, encoder_names, get_encoder, register_encoder
from remobot_ros.encoders.byol import ByolEncoder, ByolOptions, train_checkpoint
from remobot_ros.errors import ConfigError, DatasetError, EncoderError
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.replay import replay_trial
from remobot_ros.eval.runner import evaluate
from remobot_ros.eval.toy import build_demos, make_env
from remobot_ros.policies import MethodOptions, get_method
from remobot_ros.policies.vinn_byol import VinnByolOptions, fit_encoder, make

TINY = {"width": 16, "height": 12, "channels": 4, "dim": 8, "epochs": 8, "batch_size": 16}
TASK = "table_uncover"


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def frames():
    """Four toy demonstrations as 16x12 thumbnails (what BYOL trains on)."""
    return build_demos(TASK, encoder=get_encoder("thumbnail", width=16, height=12), n_demos=4)


def _episode_actions(choice, options, demos_n=4, seed=1000) -> list[int]:
    """The primitives VINN (BYOL) chooses over one toy episode (at most 12 steps)."""
    encoder = choice.create()
    demos = build_demos(TASK, encoder=encoder, n_demos=demos_n)
    policy = make(demos, options)
    env = make_env(TASK)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    actions = []
    for _ in range(12):
        action = policy.act(encoder.encode(obs)[0])
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return actions


def test_byol_trains_and_its_loss_falls(frames, tmp_path):
    options = VinnByolOptions(**TINY)
    choice = fit_encoder(frames, options, seed=0, cache_dir=tmp_path, progress=False)
    assert choice.name == "byol"
    encoder = choice.create()
    first, last = encoder.describe()["train_loss_first_last"]
    assert last < 0.7 * first, (first, last)
    assert encoder.describe()["checkpoint"].startswith("byol-")
    assert "/" not in encoder.describe()["checkpoint"]
    feats = encoder.encode(np.zeros((3, 96, 128, 3), np.uint8))
    assert feats.shape == (3, 8)
    assert feats.dtype == np.float32
    assert encoder.id.startswith("byol-")
    assert encoder.dim == 8
    sidecar = json.loads(
        (tmp_path / encoder.describe()["checkpoint"]).with_suffix(".json").read_text()
    )
    assert sidecar["method"] == "byol"
    assert sidecar["seed"] == 0
    assert sidecar["rows"] == len(frames.features)
    assert sidecar["train_seconds"] >= 0


def test_the_same_seed_gives_the_same_actions(frames, tmp_path):
    options = VinnByolOptions(**TINY)
    a = fit_encoder(frames, options, seed=3, cache_dir=tmp_path / "a", progress=False)
    b = fit_encoder(frames, options, seed=3, cache_dir=tmp_path / "b", progress=False)
    c = fit_encoder(frames, options, seed=4, cache_dir=tmp_path / "c", progress=False)
    assert a.create().id == b.create().id  # the same weights, byte for byte
    assert a.create().id != c.create().id
    assert _episode_actions(a, options) == _episode_actions(b, options)
    images = np.stack([make_env(TASK).reset(seed=s)[0] for s in range(5)])
    assert np.array_equal(a.create().encode(images), a.create().encode(images))  # inference


def test_a_cached_checkpoint_is_loaded_and_changes_train_again(frames, tmp_path, monkeypatch):
    options = VinnByolOptions(**TINY)
    first = fit_encoder(frames, options, seed=0, cache_dir=tmp_path, progress=False)
    calls = []
    real = byol.fit_byol
    monkeypatch.setattr(
        byol, "fit_byol", lambda *a, **kw: calls.append(kw["seed"]) or real(*a, **kw)
    )
    again = fit_encoder(frames, options, seed=0, cache_dir=tmp_path, progress=False)
    assert again == first
    assert calls == []
    k_only = VinnByolOptions(**TINY, k=3)  # VINN's vote is not BYOL's training
    assert fit_encoder(frames, k_only, seed=0, cache_dir=tmp_path, progress=False) == first
    assert calls == []
    other = VinnByolOptions(**{**TINY, "epochs": 7})
    assert fit_encoder(frames, other, seed=0, cache_dir=tmp_path, progress=False) != first
    assert len(calls) == 1
    fewer = build_demos(TASK, encoder=get_encoder("thumbnail", width=16, height=12), n_demos=3)
    assert fit_encoder(fewer, options, seed=0, cache_dir=tmp_path, progress=False) != first
    assert len(calls) == 2
    assert len(list(tmp_path.glob("byol-*.pt"))) == 3


def test_bad_options_and_a_missing_checkpoint_are_refused(frames, tmp_path):
    with pytest.raises(ConfigError, match=r"VinnByolOptions.lr must be > 0, got 0"):
        VinnByolOptions(lr=0.0)
    with pytest.raises(ConfigError, match=r"ema must be in \[0, 1\), got 1.0"):
        VinnByolOptions(ema=1.0)
    with pytest.raises(ConfigError, match="temperature must be > 0"):
        VinnByolOptions(temperature=-1.0)
    with pytest.raises(ConfigError, match="epochs"):
        VinnByolOptions(epochs=0)
    with pytest.raises(ConfigError, match=r"jitter must be in \[0, 1\)"):
        ByolOptions(jitter=1.5)
    with pytest.raises(EncoderError, match=r"needs its weights .*vinn_byol.*--encoder byol"):
        get_encoder("byol")
    with pytest.raises(EncoderError, match="does not exist: train one"):
        ByolEncoder(checkpoint=tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(EncoderError, match="unreadable"):
        ByolEncoder(checkpoint=tmp_path / "junk.pt")
    wrong = ByolOptions(**{**TINY, "width": 32, "height": 24})
    with pytest.raises(DatasetError, match="BYOL trains on thumbnail-32x24 frames"):
        train_checkpoint(frames, wrong, seed=0, cache_dir=tmp_path)
    with pytest.raises(ConfigError, match="needs a cache_dir"):
        train_checkpoint(frames, ByolOptions(**TINY), seed=0, cache_dir=None)


def _tiny_run(out, **kw) -> EvalConfig:
    options = MethodOptions(vinn_byol=TINY)
    base = {"task": TASK, "env": "toy", "trials": 2, "demos": 4, "out": str(out)}
    return EvalConfig(method="vinn_byol", options=options, **{**base, **kw})


def test_vinn_byol_runs_through_the_harness_and_replays(tmp_path, monkeypatch):
    run = evaluate(_tiny_run(tmp_path), progress=False)
    assert not run.errors
    assert len(run.trials) == 2
    assert get_method("vinn_byol").title == "VINN (BYOL)"
    assert run.header["encoder_id"].startswith("byol-")
    checkpoint = run.header["encoder"]["checkpoint"]
    assert (tmp_path / "checkpoints" / checkpoint).is_file()
    saved = json.loads((run.out_dir / "run.json").read_text())
    assert saved["encoder"]["checkpoint"] == checkpoint
    assert len(saved["encoder"]["train_loss_first_last"]) == 2
    # the replay and a rerun act from the run's checkpoint: nothing is trained again
    monkeypatch.setattr(byol, "fit_byol", lambda *a, **kw: pytest.fail("trained again"))
    replayed = replay_trial(run.out_dir, 0, out=tmp_path / "replay")
    assert replayed.reproduced
    assert replayed.same_policy  # the run's encoder weights
    recorded = next(t for t in run.trials if t["index"] == 0)
    assert replayed.replayed["actions"] == recorded["actions"]
    again = evaluate(_tiny_run(tmp_path, trials=3), progress=False)
    assert [t["actions"] for t in sorted(again.trials, key=lambda t: t["index"])][:2] == [
        t["actions"] for t in sorted(run.trials, key=lambda t: t["index"])
    ]


def test_a_worker_without_the_drivers_files_gets_the_checkpoint_from_the_payload(
    frames, tmp_path, monkeypatch
):
    """A Ray worker on another machine cannot read ``<out>/checkpoints/``: the payload
    carries the checkpoint's bytes and the worker writes its own copy, from which the
    same encoder (same id, same features) is built; where the driver's file is there
    with the same bytes, it is used as it is."""
    from remobot_ros.eval.executors import CHECKPOINT_CACHE, Payload, local_encoder, with_checkpoint

    choice = fit_encoder(
        frames, VinnByolOptions(**TINY), seed=0, cache_dir=tmp_path / "out", progress=False
    )
    driver = choice.create()
    config = _tiny_run(tmp_path / "out")
    payload = with_checkpoint(
        Payload(config=config, recipe=None, env_factory="toy", encoder=choice)
    )
    assert payload.checkpoint == (driver.path.name, driver.path.read_bytes())
    assert local_encoder(payload) == choice  # one machine: the driver's own file
    node = tmp_path / "other_node_tmp"
    node.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(node))
    driver.path.unlink()  # not on this node
    local = local_encoder(payload)
    copy = dict(local.options)["checkpoint"]
    assert copy.startswith(str(node / CHECKPOINT_CACHE))
    worker = local.create()
    assert (worker.id, worker.describe()) == (driver.id, driver.describe())
    images = np.random.default_rng(0).integers(0, 256, (3, 24, 32, 3), dtype=np.uint8)
    np.testing.assert_array_equal(worker.encode(images), driver.encode(images))
    assert local_encoder(payload) == local  # the copy is written once, then reused
    plain = Payload(config=config, recipe=None, env_factory="toy")
    assert with_checkpoint(plain).checkpoint is None  # the thumbnail: nothing to carry


@pytest.fixture
def tiny_byol_default():
    """``--encoder byol`` trains with BYOL's defaults (minutes): a tiny variant here."""
    register_encoder(
        "byol", ByolEncoder, fit=functools.partial(byol.fit_for_run, options=ByolOptions(**TINY))
    )
    yield
    register_encoder("byol", ByolEncoder, fit=byol.fit_for_run)


def test_encoder_byol_serves_any_method(tiny_byol_default, tmp_path, capsys):
    assert "byol" in encoder_names()
    code = main(
        [
            "eval", "--env", "toy", "--task", TASK, "--method", "vinn", "--encoder", "byol",
            "--trials", "2", "--demos", "4", "--out", str(tmp_path), "--no-progress",
        ]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    [run_json] = tmp_path.glob(f"{TASK}/vinn/*/run.json")
    header = json.loads(run_json.read_text())
    assert header["encoder_id"].startswith("byol-")
    assert header["demonstrations"]["encoder_id"] == header["encoder_id"]
    assert (tmp_path / "checkpoints" / header["encoder"]["checkpoint"]).is_file()
    # the same training as vinn_byol's with the same BYOL options: one checkpoint
    run = evaluate(_tiny_run(tmp_path), progress=False)
    assert run.header["encoder_id"] == header["encoder_id"]
    assert len(list((tmp_path / "checkpoints").glob("byol-*.pt"))) == 1
    replayed = replay_trial(run_json.parent, 0, out=tmp_path / "replay")
    assert replayed.reproduced
    assert replayed.same_policy
    # weights other than the run's (the checkpoint retrained otherwise) are told apart
    header["encoder_id"] = "byol-0000000000000000"
    run_json.write_text(json.dumps(header))
    assert not replay_trial(run_json.parent, 0, out=tmp_path / "replay2").same_policy


@pytest.fixture(scope="module")
def bag_root(tmp_path_factory):
    """Three synthetic demonstration bags of table_uncover (64x48 frames)."""
    from remobot_ros.bags.synthetic import write_synthetic_demo
    from remobot_ros.primitives import Primitive

    root = tmp_path_factory.mktemp("bags")
    plans = [
        "body_forward body_forward arm_down grasp arm_left release",
        "body_left arm_up arm_up grasp body_backward release",
        "body_turn_left body_forward arm_down grasp arm_right release",
    ]
    for seed, plan in enumerate(plans):
        actions = [Primitive[name.upper()] for name in plan.split()]
        write_synthetic_demo(
            root / TASK / f"demo_{seed:03d}", actions, seed=seed, height=48, width=64
        )
    return root


def _node_primitives(parts, frames) -> list[int]:
    """The node's step protocol (PolicyLoop) over ``frames``, one acknowledgement after each
    decision: the primitives it publishes."""
    from remobot_ros.nodes.policy_loop import PolicyLoop, PolicyNodeConfig

    loop = PolicyLoop(encoder=parts.encoder, policy=parts.policy, config=PolicyNodeConfig())
    out, now = [], 1_000
    for rgb in frames:
        decision = loop.on_frame(rgb, now + 1, now + 2)
        assert decision is not None
        out.append(int(decision.primitive))
        loop.on_executed(None, now + 3)
        now += 1_000
    return out


def _frames() -> list[np.ndarray]:
    from remobot_ros.bags.synthetic import synthetic_frame

    return [
        synthetic_frame(step, seed=seed, height=48, width=64)
        for seed in (0, 1, 2, 7)
        for step in range(6)
    ]


def test_the_policy_node_trains_byol_at_start_and_acts_as_the_evaluation(bag_root, tmp_path):
    from remobot_ros.eval.runner import load_demos, method_recipe, observed_encoder
    from remobot_ros.nodes.policy_loop import PolicyNodeConfig
    from remobot_ros.nodes.policy_node import load_parts

    options = MethodOptions(vinn_byol=TINY)
    config = EvalConfig(
        task=TASK, method="vinn_byol", env="toy", dataset="bags", bags=str(bag_root), demos=3,
        out=str(tmp_path / "run"), options=options,
    )  # fmt: skip
    encoder = observed_encoder(config).create()
    demos = load_demos(config, encoder=encoder)
    policy = method_recipe(config, demos).build()
    policy.reset()
    expected = [policy.act(encoder.encode(rgb)[0]) for rgb in _frames()]
    assert len(set(expected)) > 1  # the frames tell demonstration states apart
    node_config = PolicyNodeConfig(
        dataset=str(bag_root / TASK), method="vinn_byol", options=options,
        cache_dir=str(tmp_path / "node-cache"),
    )  # fmt: skip
    parts = load_parts(node_config)  # trains BYOL on the bags' frames (its own cache)
    assert parts.encoder.id == encoder.id  # the same weights as the evaluation's
    assert list((tmp_path / "node-cache" / "checkpoints").glob("byol-*.pt"))
    assert _node_primitives(parts, _frames()) == expected
    assert load_parts(node_config).encoder.id == encoder.id  # a restart loads the cache


def test_the_policy_node_runs_any_method_with_encoder_byol(tiny_byol_default, bag_root, tmp_path):
    from remobot_ros.nodes.policy_loop import PolicyNodeConfig
    from remobot_ros.nodes.policy_node import load_parts

    config = PolicyNodeConfig(
        dataset=str(bag_root / TASK), method="vinn", encoder="byol",
        cache_dir=str(tmp_path / "c"),
    )  # fmt: skip
    parts = load_parts(config)
    assert parts.encoder.id.startswith("byol-")
    assert parts.dataset.encoder_id == parts.encoder.id
    assert parts.dataset.features.shape[1] == TINY["dim"]
    assert len(_node_primitives(parts, _frames()[:4])) == 4
