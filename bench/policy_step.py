"""Decision time of ReMoBotPolicy (no encoder) against a plain top-1 cosine lookup.

Synthetic demonstrations: every episode follows one shared random-walk "task
path" in D=384 at its own speed, with its own offset and frame noise, so that
the K nearest states come from several episodes at similar progress, as with
real demonstrations. The robot follows a held-out episode of the same kind.

For each dataset size, each rollout resets the policy and makes 60 decisions;
the decision at history t in {1, 20, 40, 60} is timed. The baseline (VINN-like
top-1 cosine lookup over pre-normalised float32 rows) is timed on the same
frames, interleaved with the policy (same frame, back to back), so both see
the same machine load. Prints one JSON object.

    python bench/policy_step.py [--quick]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import time

import numpy as np

from remobot_ros.primitives import NUM_PRIMITIVES
from remobot_ros.retrieval import VARIANTS, ReMoBotPolicy, RetrievalDataset

DIM = 384
HISTORIES = (1, 20, 40, 60)
STEPS = max(HISTORIES)


def make_episode(rng: np.random.Generator, path: np.ndarray, length: int) -> np.ndarray:
    """(length, D) float32: the task path at a random speed, offset and noise."""
    progress = np.clip(np.cumsum(rng.uniform(0.6, 1.4, size=length)) - 1, 0, len(path) - 1)
    frames = path[np.round(progress).astype(int)]
    offset = rng.normal(scale=0.5, size=DIM)
    return (frames + offset + rng.normal(scale=0.3, size=frames.shape)).astype(np.float32)


def make_data(rng: np.random.Generator, episodes: int, length: int):
    path = np.cumsum(rng.normal(scale=0.4, size=(length + 20, DIM)), axis=0) + 5.0
    feats = np.concatenate([make_episode(rng, path, length) for _ in range(episodes)])
    acts = rng.choice(
        NUM_PRIMITIVES, size=len(feats), p=rng.dirichlet(np.full(NUM_PRIMITIVES, 0.5))
    )
    eps = np.repeat(np.arange(episodes), length)
    ds = RetrievalDataset.from_arrays(feats, acts, eps, encoder_id="synthetic")
    return ds, path


class TopOneCosine:
    """The baseline: action of the single nearest state by cosine similarity."""

    def __init__(self, ds: RetrievalDataset) -> None:
        f = ds.features
        self.unit = (f / np.linalg.norm(f, axis=1, keepdims=True)).astype(np.float32)
        self.actions = ds.actions

    def act(self, feature: np.ndarray) -> int:
        q = feature / np.linalg.norm(feature)
        return int(self.actions[int(np.argmax(self.unit @ q))])


def stats(samples_ns: list[int]) -> dict[str, float]:
    ms = np.asarray(samples_ns) / 1e6
    return {
        "p50_ms": round(float(np.percentile(ms, 50)), 4),
        "p99_ms": round(float(np.percentile(ms, 99)), 4),
        "n": len(ms),
    }


def time_size(rng, *, episodes: int, length: int, rollouts: int, variants: tuple[str, ...]):
    ds, path = make_data(rng, episodes, length)
    queries = [make_episode(rng, path, STEPS) for _ in range(rollouts)]
    t0 = time.perf_counter()
    policies = {name: ReMoBotPolicy(ds, k=10, l=5, **VARIANTS[name]) for name in variants}
    setup_s = (time.perf_counter() - t0) / len(variants)
    baseline = TopOneCosine(ds)
    out: dict[str, object] = {
        "num_states": ds.num_states,
        "episodes": episodes,
        "episode_length": length,
        "dim": DIM,
        "rollouts": rollouts,
        "policy_setup_s": round(setup_s, 3),
    }
    for name, policy in policies.items():
        samples: dict[int, list[int]] = {t: [] for t in HISTORIES}
        cpu: dict[int, list[int]] = {t: [] for t in HISTORIES}  # process CPU time, all threads
        base_ns: list[int] = []
        skipped = solved = 0
        for q in queries:
            policy.reset()
            for t in range(1, STEPS + 1):
                # baseline and policy on the same frame, back to back: same machine load
                t0 = time.perf_counter_ns()
                baseline.act(q[t - 1])
                t1 = time.perf_counter_ns()
                c1 = time.process_time_ns()
                policy.act(q[t - 1])
                c2 = time.process_time_ns()
                t2 = time.perf_counter_ns()
                base_ns.append(t1 - t0)
                if t in samples:
                    samples[t].append(t2 - t1)
                    cpu[t].append(c2 - c1)
                if name == "remobot" and t > 1:
                    ws = [c.w for c in policy.explain().candidates]
                    skipped += sum(w is None for w in ws)
                    solved += sum(w is not None for w in ws)
        base_p50 = float(np.percentile(base_ns, 50))
        row: dict[str, object] = {"baseline_top1_cosine": stats(base_ns)}
        for t, ns in samples.items():
            s = stats(ns)
            s["ratio_to_baseline_p50"] = round(float(np.percentile(ns, 50)) / base_p50, 1)
            s["cpu_p50_ms"] = round(float(np.percentile(cpu[t], 50)) / 1e6, 4)
            row[f"t={t}"] = s
        if name == "remobot":
            row["ot_solves_skipped_by_bound"] = round(skipped / max(1, skipped + solved), 3)
        out[name] = row
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rollouts (smoke run)")
    args = parser.parse_args()
    rng = np.random.default_rng(2026)
    small_rollouts, big_rollouts = (4, 2) if args.quick else (30, 15)
    gc.collect()
    result = {
        "bench": "policy_step",
        "what": "ReMoBotPolicy.act decision time without encoder, k=10, l=5",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "load_average_1min_at_start": round(os.getloadavg()[0], 2),
        "paper_sized": time_size(
            rng, episodes=20, length=45, rollouts=small_rollouts, variants=tuple(VARIANTS)
        ),
        "large": time_size(
            rng, episodes=2000, length=50, rollouts=big_rollouts, variants=("remobot",)
        ),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
