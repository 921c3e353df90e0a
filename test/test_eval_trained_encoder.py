"""A method that observes through an encoder it trains first (``TRAINED_ENCODER``, as VINN
with BYOL does): trained once where the run is prepared, on the demonstrations' frames;
the demonstrations and every trial then see its features. (Trial worker processes of
``--workers > 1`` know the methods their imports register, so such a test method runs
serially: see CONTRIBUTING.md.)"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from remobot_ros.config import option, validate
from remobot_ros.errors import ConfigError
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.runner import evaluate
from remobot_ros.nodes.policy_loop import PolicyNodeConfig
from remobot_ros.nodes.policy_node import make_encoder
from remobot_ros.policies import (
    TRAINED_ENCODER,
    EncoderChoice,
    MethodSpec,
    register_method,
    unregister_method,
)

FIT_CALLS: list[tuple[tuple[int, ...], int, str]] = []


@dataclass(frozen=True, kw_only=True)
class TrainedOptions:
    width: int = option(8, "frames the encoder is trained on, width", minimum=1)
    height: int = option(6, "frames the encoder is trained on, height", minimum=1)

    def __post_init__(self) -> None:
        validate(self)


def fit_encoder(frames, options, *, seed, cache_dir, progress) -> EncoderChoice:
    """'Trains' a smaller thumbnail: what matters is that it is another encoder than the
    frames it was given, so the test sees which one every part used."""
    FIT_CALLS.append((frames.features.shape, seed, str(cache_dir)))
    return EncoderChoice("thumbnail", (("width", 4), ("height", 3)))


class Nearest:
    def __init__(self, features: np.ndarray, actions: np.ndarray) -> None:
        self.features, self.actions = features, actions

    def reset(self) -> None:
        pass

    def act(self, feature: np.ndarray) -> int:
        assert feature.shape == (4 * 3 * 3,)  # the trained encoder's, in every trial
        return int(self.actions[np.argmin(((self.features - feature) ** 2).sum(axis=1))])


def make(demos, options, trained=None) -> Nearest:
    assert demos.features.shape[1] == 4 * 3 * 3
    return Nearest(demos.features, demos.actions)


SPEC = MethodSpec(
    name="trained_nearest",
    title="Trained nearest",
    options="trained_nearest",
    config=TrainedOptions,
    make=make,
    observes=TRAINED_ENCODER,
    fit_encoder=fit_encoder,
)


@pytest.fixture
def registered():
    FIT_CALLS.clear()
    register_method(SPEC)
    yield
    unregister_method(SPEC.name)


def _config(tmp_path, **kw) -> EvalConfig:
    base = {"task": "table_uncover", "env": "toy", "trials": 3, "demos": 4, "out": str(tmp_path)}
    return EvalConfig(method=SPEC.name, **{**base, **kw})


def test_trained_once_on_the_frames_and_observed_everywhere(registered, tmp_path):
    serial = evaluate(_config(tmp_path / "serial"), progress=False)
    assert len(FIT_CALLS) == 1
    shape, seed, cache = FIT_CALLS[0]
    assert shape[1] == 8 * 6 * 3  # trained on the options' frames
    assert seed == 0
    assert cache == str(tmp_path / "serial" / "checkpoints")
    assert serial.header["encoder_id"] == "thumbnail-4x3"
    assert not serial.errors
    again = evaluate(_config(tmp_path / "again"), progress=False)
    assert [t["actions"] for t in again.trials] == [t["actions"] for t in serial.trials]


def test_a_fit_encoder_goes_with_trained_encoder_only():
    with pytest.raises(ConfigError, match="a fit_encoder goes with observes='trained encoder'"):
        MethodSpec(
            name="x", title="X", options="x", config=TrainedOptions, make=make,
            fit_encoder=fit_encoder,
        )  # fmt: skip
    with pytest.raises(ConfigError, match="a fit_encoder goes with"):
        MethodSpec(
            name="x", title="X", options="x", config=TrainedOptions, make=make,
            observes=TRAINED_ENCODER,
        )  # fmt: skip


def test_the_policy_node_trains_such_an_encoder_on_its_bags_frames(registered, tmp_path):
    from remobot_ros.bags.synthetic import write_synthetic_demo
    from remobot_ros.primitives import Primitive

    bags = tmp_path / "table_uncover"
    for seed in range(2):
        actions = [Primitive.BODY_FORWARD, Primitive.GRASP, Primitive.ARM_LEFT]
        write_synthetic_demo(bags / f"demo_{seed:03d}", actions, seed=seed, height=48, width=64)
    config = PolicyNodeConfig(method=SPEC.name, dataset=str(bags), cache_dir=str(tmp_path / "c"))
    encoder = make_encoder(config, bag_dir=bags)
    assert encoder.id == "thumbnail-4x3"  # the fitted one, not the frames it was fit on
    [(shape, seed, cache)] = FIT_CALLS
    assert shape == (6, 8 * 6 * 3)  # both demonstrations' frames, at the options' size
    assert seed == 0
    assert cache == str(tmp_path / "c" / "checkpoints")
    npz = PolicyNodeConfig(method=SPEC.name, dataset=str(tmp_path / "ds.npz"))
    with pytest.raises(ConfigError, match=r"give a bag folder .*not a \.npz dataset"):
        make_encoder(npz)
