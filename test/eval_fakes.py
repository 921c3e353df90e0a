"""A result.json-shaped run for the report tests (no simulator, no trials)."""

from __future__ import annotations

from remobot_ros.tasks import TASKS


def fake(task, method, stage_counts, n=40, **config):
    """A result.json-shaped dict with the given cumulative stage counts."""
    stages = TASKS[task].stages
    cfg = {
        "task": task,
        "method": method,
        "variation": "default",
        "k": 10,
        "l": 5,
        "demos": 20,
        "seed": 0,
        "trials": n,
        **config,
    }
    return {
        "config": cfg,
        "encoder_id": "thumbnail-32x24",
        "complete": True,
        "summary": {
            "n": n,
            "stages": dict(zip(stages, stage_counts, strict=True)),
            "success": stage_counts[-1],
        },
        "path": f"{task}/{method}",
    }
