"""Evaluation: the paper's simulation tables, ablations, baselines and sweeps.

* :mod:`~remobot_ros.eval.config` - :class:`EvalConfig` (one run) and the seed scheme;
* :mod:`~remobot_ros.eval.runner` - :func:`evaluate` (parallel, resumable trials),
  :func:`run_episode`, :func:`smoke`;
* :mod:`~remobot_ros.eval.methods` - the methods behind one ``reset()/act()`` interface;
* :mod:`~remobot_ros.eval.baselines` - VINN and BC on the same features;
* :mod:`~remobot_ros.eval.stats`, :mod:`~remobot_ros.eval.report`,
  :mod:`~remobot_ros.eval.plots`, :mod:`~remobot_ros.eval.sweeps` - Fisher's test,
  tables, figures, sweeps;
* :mod:`~remobot_ros.eval.toy` - a deterministic grid world with the simulator's
  interface, for tests and CI.

Importing this package imports only the config (no scipy, matplotlib or torch).
"""

from __future__ import annotations

from remobot_ros.eval.config import EVAL_SEED_BASE, EvalConfig, eval_seed

__all__ = ["EVAL_SEED_BASE", "EvalConfig", "eval_seed"]
