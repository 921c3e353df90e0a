"""Simulator timings (JSON): physics per primitive, render per frame, a 40-step episode.

Baselines measured in the same run: one physics step of the empty world (floor and
robot, no cloth) and of each task's scene with its cloth, so the cost of the cloth
is a ratio on the same noisy machine. Per task:

* ``physics_ms_per_primitive``: mean wall time of ``Simulation.execute`` over the
  expert's first 40 primitives (no rendering);
* ``render_ms_per_frame``: one 640x480 TinyRenderer body-camera frame;
* ``episode_40_steps_s``: reset plus 40 expert steps with a rendered observation
  after each, i.e. what a lockstep bridge or an evaluation episode costs.

Usage: ``python bench/sim.py [--tasks table_uncover ...] [--steps 40]``
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from remobot_ros.tasks import TASK_NAMES
from sim_bridge.config import SimConfig
from sim_bridge.env import make_env
from sim_bridge.experts import make_expert


def physics_step_ms(env, *, steps: int = 120, with_cloth: bool = True) -> float:
    """Mean ms of one bare ``stepSimulation`` in env's world (cloth removed if asked)."""
    env.reset(seed=0)
    world = env.sim.world
    if not with_cloth:
        for panel in env.sim.scene.panels:
            world.p.removeBody(panel.body_id, physicsClientId=world.client)
        env.sim.scene.panels = []
    start = time.perf_counter()
    world.step(steps)
    return (time.perf_counter() - start) / steps * 1e3


def run_steps(env, *, seed: int, steps: int) -> tuple[list[float], list[str]]:
    """Wall ms of each of ``steps`` expert primitives (the expert keeps going past success)."""
    env.reset(seed=seed)
    expert = make_expert(env.task)
    expert.reset(env)
    times, names = [], []
    for _ in range(steps):
        primitive = expert.act(env)
        start = time.perf_counter()
        env.step(primitive)
        times.append((time.perf_counter() - start) * 1e3)
        names.append(primitive.wire_name)
    return times, names


def bench_task(task: str, *, steps: int) -> dict:
    quiet = make_env(task, config=SimConfig(render_observations=False))
    try:
        scene_step = physics_step_ms(quiet)
        rigid_step = physics_step_ms(quiet, with_cloth=False)
        physics, _ = run_steps(quiet, seed=0, steps=steps)
        skip_off = make_env(task, config=SimConfig(render_observations=False, idle_skip=False))
        try:
            physics_no_skip, _ = run_steps(skip_off, seed=0, steps=steps)
        finally:
            skip_off.close()
        renders = []
        for _ in range(5):
            start = time.perf_counter()
            quiet.render()
            renders.append((time.perf_counter() - start) * 1e3)
    finally:
        quiet.close()
    loud = make_env(task)
    try:
        start = time.perf_counter()
        times, names = run_steps(loud, seed=0, steps=steps)
        episode_s = time.perf_counter() - start
    finally:
        loud.close()
    return {
        "task": task,
        "physics_step_ms": {"scene_with_cloth": scene_step, "scene_rigid_only": rigid_step},
        "physics_ms_per_primitive": float(np.mean(physics)),
        "physics_ms_per_primitive_no_idle_skip": float(np.mean(physics_no_skip)),
        "render_ms_per_frame": float(np.median(renders)),
        f"episode_{steps}_steps_s": episode_s,
        "step_ms_with_render": {
            "mean": float(np.mean(times)),
            "max": float(np.max(times)),
        },
        "primitives": {n: names.count(n) for n in sorted(set(names))},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="*", default=list(TASK_NAMES), choices=TASK_NAMES)
    parser.add_argument("--steps", type=int, default=40)
    args = parser.parse_args()
    empty = make_env("table_uncover", config=SimConfig(render_observations=False))
    try:
        baseline = physics_step_ms(empty, with_cloth=False)
    finally:
        empty.close()
    results = {
        "machine": platform.platform(),
        "python": platform.python_version(),
        "baseline_rigid_world_step_ms": baseline,
        "physics_hz": SimConfig().physics_hz,
        "cloth_resolution": SimConfig().cloth_resolution,
        "tasks": [bench_task(t, steps=args.steps) for t in args.tasks],
    }
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
