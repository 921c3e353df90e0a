"""The learned methods' checkpoint cache: keyed by data, options, seed and version."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from remobot_ros.errors import ConfigError
from remobot_ros.policies.checkpoints import cached_training, content_digest, training_key


@dataclass(frozen=True)
class _Opts:
    hidden: int = 8


def _save(obj, path):
    np.save(path, obj, allow_pickle=False)


def _load(path):
    return np.load(path, allow_pickle=False)


def _key(**kw):
    args = {"version": 1, "data": content_digest(np.arange(6)), "options": _Opts(), "seed": 0}
    args.update(kw)
    return training_key("toy", **args)


def test_digest_follows_content_dtype_and_shape():
    a = np.arange(6, dtype=np.int64)
    assert content_digest(a) == content_digest(a.copy())
    assert content_digest(a) != content_digest(a.astype(np.int32))
    assert content_digest(a) != content_digest(a.reshape(2, 3))
    b = a.copy()
    b[3] = 9
    assert content_digest(a) != content_digest(b)


def test_key_changes_with_each_input():
    base, made_of = _key()
    assert made_of["options"] == {"hidden": 8}
    others = [
        _key(version=2)[0],
        _key(seed=1)[0],
        _key(options=_Opts(hidden=9))[0],
        _key(data=content_digest(np.arange(7)))[0],
    ]
    assert base not in others
    assert len(set(others)) == 4
    assert _key()[0] == base


def test_trains_once_then_loads(tmp_path):
    calls = []

    def fit():
        calls.append(1)
        return np.full(3, 7.0)

    key, made_of = _key()
    kw = {
        "method": "toy",
        "key": key,
        "made_of": made_of,
        "fit": fit,
        "save": _save,
        "load": _load,
        "suffix": "npy",
    }
    first, path, loaded = cached_training(tmp_path / "ck", **kw, provenance={"bags": ["a"]})
    assert not loaded
    assert path.is_file()
    assert calls == [1]
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["key"] == key
    assert sidecar["seed"] == 0
    assert sidecar["provenance"] == {"bags": ["a"]}
    again, path2, loaded2 = cached_training(tmp_path / "ck", **kw)
    assert loaded2
    assert path2 == path
    assert calls == [1]
    np.testing.assert_array_equal(first, again)
    assert sorted(p.name for p in path.parent.iterdir()) == sorted(
        [path.name, path.with_suffix(".json").name]
    )


def test_damaged_checkpoint_is_retrained(tmp_path):
    key, made_of = _key()
    kw = {
        "method": "toy",
        "key": key,
        "made_of": made_of,
        "save": _save,
        "load": _load,
        "suffix": "npy",
    }
    _, path, _ = cached_training(tmp_path, fit=lambda: np.ones(2), **kw)
    path.write_bytes(b"not a numpy file")
    out, _, loaded = cached_training(tmp_path, fit=lambda: np.zeros(2), **kw)
    assert not loaded
    assert out.tolist() == [0.0, 0.0]


def test_failed_save_leaves_no_file(tmp_path):
    key, made_of = _key()

    def bad_save(obj, path):
        path.write_bytes(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        cached_training(
            tmp_path,
            method="toy",
            key=key,
            made_of=made_of,
            fit=lambda: 1,
            save=bad_save,
            load=_load,
        )
    assert list(tmp_path.iterdir()) == []


def test_none_always_trains_and_file_refused(tmp_path):
    key, made_of = _key()
    calls = []
    for _ in range(2):
        cached_training(
            None,
            method="toy",
            key=key,
            made_of=made_of,
            fit=lambda: calls.append(1),
            save=_save,
            load=_load,
        )
    assert calls == [1, 1]
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(ConfigError, match="is not a folder"):
        cached_training(
            f, method="toy", key=key, made_of=made_of, fit=lambda: 1, save=_save, load=_load
        )
