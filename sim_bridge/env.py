"""The Gymnasium environment of the three tasks (no ROS imports).

::

    env = make_env("table_uncover", variation="default")
    obs, info = env.reset(seed=3)              # obs: (480, 640, 3) uint8 RGB, body camera
    obs, reward, terminated, truncated, info = env.step("body_forward")

``step`` takes a wire name, an id or a :class:`~remobot_ros.primitives.Primitive`
(unknown ones raise ``UnknownPrimitiveError``). ``info`` holds ``stages`` (the
task's stages in order, cumulative), ``success``, ``noop``/``noop_reason``,
``step``, ``primitive``, ``cloth_ok``, ``holding``, ``grasped_nodes``, ``seed``,
``variation``, ``task`` and ``sim_time_s``. An episode terminates on success or
when the cloth is no longer sane (then no stage is updated); it is truncated at
the task's ``max_steps``. The reward is 1.0 on the step that succeeds, else 0.

One episode per process, for evaluations: PyBullet keeps state from one episode to
the next inside a process even across physics clients (measured: a Curtain Open
material episode after another one of that task and variation diverges from step 1,
the same primitives then ending in failure where the same episode in a fresh process
succeeds; a previous episode of another task, or a bare client, changes nothing). So
:func:`make_env` is marked :func:`~remobot_ros.eval.episodes.fresh_process_per_trial`:
the evaluation executors run each trial in a process of its own, and a trial (a seed)
is the same episode on the pool, on Ray and in ``remobot eval replay``. Its fork server
imports ``pybullet`` once (no client, no episode: the state the processes fork from),
so a trial does not import it again nor print its build banner.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from remobot_ros.errors import ConfigError
from remobot_ros.eval.episodes import fresh_process_per_trial
from remobot_ros.primitives import NUM_PRIMITIVES, Primitive, parse_primitive
from remobot_ros.tasks import TaskSpec, check_variation
from sim_bridge.config import SimConfig
from sim_bridge.simulation import Outcome, Simulation
from sim_bridge.task_registry import SimTask, sim_task


class SimEnv(gym.Env):
    """One task in one variation; every episode is fixed by (task, variation, seed).

    ``task`` is the resolved :class:`~sim_bridge.task_registry.SimTask` (``make_env``
    resolves a name); ``sim_task`` holds it, ``spec`` its spec and ``task`` its name.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}  # noqa: RUF012 - gym API

    def __init__(
        self, task: SimTask, *, variation: str = "default", config: SimConfig | None = None
    ):
        if not isinstance(task, SimTask):
            raise ConfigError(
                f"SimEnv takes a SimTask (sim_bridge.task_registry.sim_task), got {task!r}: "
                "make_env(name) resolves a task name"
            )
        self.sim_task = task
        self.spec: TaskSpec = task.spec
        self.task = task.name
        self.variation = check_variation(variation)
        self.config = config if config is not None else SimConfig()
        self.render_mode = "rgb_array"
        h, w = self.config.image_height, self.config.image_width
        self.observation_space = gym.spaces.Box(0, 255, shape=(h, w, 3), dtype=np.uint8)
        self.action_space = gym.spaces.Discrete(NUM_PRIMITIVES)
        self.sim = Simulation(task, config=self.config)
        self._stages: dict[str, bool] = {}
        self._step = 0
        self._seed: int | None = None
        self._next_seed = self.config.seed if self.config.seed is not None else 0
        self._cloth_ok = True
        #: the info of the last reset() or step(), None before the first reset()
        self.last_info: dict[str, Any] | None = None

    # -- Gymnasium API ----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start the episode ``seed`` (None: the config's seed, then counting up)."""
        if seed is None:
            seed = self._next_seed
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ConfigError(f"seed must be an int >= 0, got {seed!r}")
        seed = int(seed)
        super().reset(seed=seed)
        self._seed, self._next_seed = seed, seed + 1
        self.sim.load(self.sim.draw(self.variation, seed))
        self._step = 0
        self._stages = dict.fromkeys(self.spec.stages, False)
        self._cloth_ok = True
        self._update_stages()
        self.last_info = self._info(primitive=None, noop=False, reason=None, grasped=0)
        return self._observe(), self.last_info

    def step(
        self, action: str | int | Primitive
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Execute one primitive; see the module doc for the returned tuple."""
        if self._seed is None:
            raise RuntimeError("call reset() before step()")
        primitive = parse_primitive(int(action) if isinstance(action, np.integer) else action)
        return self.after_motion(self.sim.execute(primitive), primitive=primitive)

    def after_motion(
        self, outcome: Outcome, *, primitive: Primitive | None = None
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Count one step whose motion already ran on :attr:`sim` (the Spot emulator runs
        robot commands so), update the stages; returns what :meth:`step` returns."""
        if self._seed is None:
            raise RuntimeError("call reset() before after_motion()")
        was_success = self.success
        self._step += 1
        self._update_stages()
        success = self.success
        terminated = success or not self._cloth_ok
        truncated = not terminated and self._step >= self.spec.max_steps
        reward = 1.0 if success and not was_success else 0.0
        info = self._info(
            primitive=primitive, noop=outcome.noop, reason=outcome.reason, grasped=outcome.grasped
        )
        self.last_info = info
        return self._observe(), reward, terminated, truncated, info

    def render(self) -> np.ndarray:  # type: ignore[override]
        """The body camera frame (Gymnasium's ``rgb_array`` mode): (H, W, 3) uint8."""
        return self.sim.render_body()

    def close(self) -> None:
        self.sim.close()

    # -- extras -----------------------------------------------------------------------
    def render_external(self, *, width: int = 640, height: int = 480) -> np.ndarray:
        """Third-person view of the scene: (height, width, 3) uint8 RGB."""
        return self.sim.render_external(width=width, height=height)

    def state_digest(self) -> str:
        """Hash of the robot state and every cloth node (equal digests = equal states)."""
        return self.sim.digest()

    @property
    def stages(self) -> dict[str, bool]:
        return dict(self._stages)

    @property
    def success(self) -> bool:
        return self._stages[self.spec.stages[-1]]

    @property
    def step_count(self) -> int:
        return self._step

    # -- internals --------------------------------------------------------------------
    def _update_stages(self) -> None:
        nodes = self.sim.nodes()
        self._cloth_ok = self.sim.scene.cloth_ok(nodes)
        if not self._cloth_ok:
            return
        now = self.sim.scene.stages_now(self.sim.base_pose(), nodes, holding=self.sim.holding)
        reached = True
        for name in self.spec.stages:  # stages are ordered: a later one needs the earlier
            reached = reached and (self._stages[name] or now[name])
            self._stages[name] = reached

    def _observe(self) -> np.ndarray:
        if self.config.render_observations:
            return self.sim.render_body()
        return np.zeros(self.observation_space.shape, dtype=np.uint8)

    def _info(
        self, *, primitive: Primitive | None, noop: bool, reason: str | None, grasped: int
    ) -> dict[str, Any]:
        return {
            "task": self.task,
            "variation": self.variation,
            "seed": self._seed,
            "step": self._step,
            "primitive": primitive.wire_name if primitive is not None else None,
            "stages": dict(self._stages),
            "success": self.success,
            "noop": noop,
            "noop_reason": reason,
            "cloth_ok": self._cloth_ok,
            "holding": self.sim.holding,
            "grasped_nodes": grasped,
            "sim_time_s": self.sim.world.time_s,
        }


@fresh_process_per_trial(preload=("pybullet",))
def make_env(
    task: str | TaskSpec | SimTask, variation: str = "default", config: SimConfig | None = None
) -> SimEnv:
    """The environment of ``task`` (a name of ``remobot_ros.tasks.TASKS``, its spec or its
    :class:`~sim_bridge.task_registry.SimTask`) in ``variation``: the one place a name is
    resolved on the way to the scene.

    Raises:
        ConfigError: an unknown task or variation.
    """
    return SimEnv(sim_task(task), variation=variation, config=config)
