"""RetrievalDataset: validation, subsets and the .npz round trip."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from remobot_ros.errors import DatasetError
from remobot_ros.primitives import NUM_PRIMITIVES, Primitive
from remobot_ros.retrieval import RetrievalDataset
from remobot_ros.retrieval import dataset as dataset_module


def demos(*lengths: int, dim: int = 5, seed: int = 0):
    """Features, actions and episode ids (ids 10, 11, ...) for episodes of these lengths."""
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    feats = rng.normal(size=(n, dim)).astype(np.float32)
    acts = rng.integers(0, NUM_PRIMITIVES, size=n)
    eps = np.repeat(np.arange(10, 10 + len(lengths)), lengths)
    return feats, acts, eps


def test_from_arrays_fills_every_attribute():
    feats, acts, eps = demos(3, 1, 4)
    ds = RetrievalDataset.from_arrays(
        feats.astype(np.float64), acts, eps, encoder_id="thumbnail", provenance={"bags": ["a"]}
    )
    assert ds.features.dtype == np.float32
    assert (ds.actions.dtype, ds.episodes.dtype, ds.steps.dtype) == (np.int64,) * 3
    np.testing.assert_array_equal(ds.steps, [0, 1, 2, 0, 0, 1, 2, 3])
    assert (ds.num_states, ds.num_episodes, ds.dim, len(ds)) == (8, 3, 5, 8)
    assert ds.episode_ids == (10, 11, 12)
    assert ds.episode_rows(12) == slice(4, 8)
    np.testing.assert_array_equal(ds.row_starts, [0, 0, 0, 3, 4, 4, 4, 4])
    assert ds.encoder_id == "thumbnail"
    assert ds.provenance == {"bags": ["a"]}
    with pytest.raises(ValueError, match="read-only"):
        ds.features[0, 0] = 1.0
    feats[0, 0] = 99.0  # the dataset keeps its own copy
    assert ds.features[0, 0] != 99.0
    assert "num_states=8" in repr(ds)


def test_primitives_and_given_steps_are_accepted():
    feats, _, eps = demos(2, 2)
    acts = [Primitive.GRASP, Primitive.RELEASE, Primitive.ARM_UP, Primitive.BODY_LEFT]
    ds = RetrievalDataset.from_arrays(feats, acts, eps, steps=[0, 1, 0, 1])
    assert ds.actions.tolist() == [12, 13, 10, 2]


def test_save_load_round_trip(tmp_path):
    feats, acts, eps = demos(4, 6, 2, dim=7)
    prov = {"bags": {"demo_000": "sha256:abc"}, "task": "gap_cover", "n": 3}
    ds = RetrievalDataset.from_arrays(feats, acts, eps, encoder_id="dinov2-small", provenance=prov)
    path = ds.save(tmp_path / "table.npz")
    assert sorted(os.listdir(tmp_path)) == ["table.npz"]  # no temp file left
    back = RetrievalDataset.load(path)
    for name in ("features", "actions", "episodes", "steps"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
        assert getattr(back, name).dtype == getattr(ds, name).dtype
    assert back.encoder_id == "dinov2-small"
    assert back.provenance == prov
    # saving again replaces the file in place
    ds.subset([11]).save(path)
    assert RetrievalDataset.load(path).num_states == 6


def test_failed_save_leaves_nothing_behind(tmp_path, monkeypatch):
    feats, acts, eps = demos(3)
    ds = RetrievalDataset.from_arrays(feats, acts, eps)

    def broken(file, **arrays):
        file.write(b"half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(dataset_module.np, "savez", broken)
    with pytest.raises(OSError, match="disk full"):
        ds.save(tmp_path / "x.npz")
    assert os.listdir(tmp_path) == []


def test_subset_keeps_the_chosen_episodes_in_row_order():
    feats, acts, eps = demos(2, 3, 4)
    ds = RetrievalDataset.from_arrays(feats, acts, eps, provenance={"k": 1})
    sub = ds.subset([12, 10, 12])
    assert sub.episode_ids == (10, 12)
    np.testing.assert_array_equal(sub.features, np.concatenate([feats[:2], feats[5:]]))
    np.testing.assert_array_equal(sub.steps, [0, 1, 0, 1, 2, 3])
    assert sub.provenance == {"k": 1}
    with pytest.raises(DatasetError, match=r"episode id\(s\) 7 not in the dataset"):
        ds.subset([10, 7])
    with pytest.raises(DatasetError, match="at least one episode"):
        ds.subset([])
    with pytest.raises(DatasetError, match="no episode 3"):
        ds.episode_rows(3)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda f, a, e: (f[:, None], a, e), r"2-D \(N, D\)"),
        (lambda f, a, e: (f[:0], a[:0], e[:0]), "empty"),
        (lambda f, a, e: (f[:, :0], a, e), "0 columns"),
        (lambda f, a, e: (f[:-1], a, e), "actions has 6 entries but features has 5 rows"),
        (lambda f, a, e: (f, a, e[:-1]), "episodes has 5 entries"),
        (lambda f, a, e: (f.astype(str), a, e), "real numbers"),
        (lambda f, a, e: (np.where(np.arange(6)[:, None] == 4, np.nan, f), a, e), "row 4"),
        (lambda f, a, e: (np.where(np.arange(6)[:, None] == 2, np.inf, f), a, e), "row 2"),
        (lambda f, a, e: (f.astype(np.float64) * 1e39, a, e), "not finite in float32"),
        (
            lambda f, a, e: (np.where(np.arange(6)[:, None] == 1, 0.0, f), a, e),
            "row 1 is all zeros",
        ),
        (lambda f, a, e: (f, np.where(np.arange(6) == 3, 14, a), e), r"row 3 is 14.*0\.\.13"),
        (lambda f, a, e: (f, np.where(np.arange(6) == 0, -1, a), e), "row 0 is -1"),
        (lambda f, a, e: (f, a.astype(float), e), "actions must hold integers"),
        (lambda f, a, e: (f, a, e + 0.5), "episodes must hold integers"),
        (lambda f, a, e: (f, a, e.astype(bool)), "episodes must hold integers"),
        (lambda f, a, e: (f, a, np.array([0, 0, 1, 1, 0, 0])), "episode 0 is split"),
        (lambda f, a, e: (f, a[:, None], e), "actions must be a 1-D"),
    ],
)
def test_bad_arrays_are_rejected(change, match):
    f, a, e = demos(3, 3)
    with pytest.raises(DatasetError, match=match):
        RetrievalDataset.from_arrays(*change(f, a, e))


def test_bad_steps_encoder_and_provenance_are_rejected():
    f, a, e = demos(3, 2)
    with pytest.raises(DatasetError, match="steps row 2 is 3 but row 2 is step 2 of episode 10"):
        RetrievalDataset.from_arrays(f, a, e, steps=[0, 1, 3, 0, 1])
    with pytest.raises(DatasetError, match="steps must be a 1-D"):
        RetrievalDataset.from_arrays(f, a, e, steps=np.zeros((5, 1), dtype=int))
    with pytest.raises(DatasetError, match="encoder_id"):
        RetrievalDataset.from_arrays(f, a, e, encoder_id="")
    with pytest.raises(DatasetError, match="JSON"):
        RetrievalDataset.from_arrays(f, a, e, provenance={"x": object()})
    with pytest.raises(DatasetError, match="mapping"):
        RetrievalDataset.from_arrays(f, a, e, provenance=["bag"])


def test_corrupt_and_foreign_files_are_rejected(tmp_path):
    with pytest.raises(DatasetError, match="no retrieval dataset file"):
        RetrievalDataset.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(DatasetError, match="cannot read retrieval dataset"):
        RetrievalDataset.load(junk)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.ones(3))
    with pytest.raises(DatasetError, match="no 'header' array"):
        RetrievalDataset.load(foreign)
    f, a, e = demos(2)
    good = RetrievalDataset.from_arrays(f, a, e).save(tmp_path / "good.npz")
    arrays = dict(np.load(good))

    def rewrite(name, **changes):
        out = tmp_path / name
        np.savez(out, **{**arrays, **changes})
        return out

    header = json.loads(str(arrays["header"]))
    other = rewrite("other.npz", header=np.array(json.dumps({**header, "format": "x"})))
    with pytest.raises(DatasetError, match="header format is 'x'"):
        RetrievalDataset.load(other)
    newer = rewrite("newer.npz", header=np.array(json.dumps({**header, "version": 99})))
    with pytest.raises(DatasetError, match="version 99"):
        RetrievalDataset.load(newer)
    bad_json = rewrite("bad_json.npz", header=np.array("{not json"))
    with pytest.raises(DatasetError, match="JSONDecodeError"):
        RetrievalDataset.load(bad_json)
    arrays.pop("steps")
    with pytest.raises(DatasetError, match="lacks array"):
        RetrievalDataset.load(rewrite("no_steps.npz"))
    arrays["steps"] = np.array([0, 5])
    with pytest.raises(DatasetError, match="steps row 1 is 5"):
        RetrievalDataset.load(rewrite("bad_steps.npz"))
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:-40])
    with pytest.raises(DatasetError, match="cannot read"):
        RetrievalDataset.load(truncated)
