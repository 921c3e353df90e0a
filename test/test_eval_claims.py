"""The paper's claims checked against runs: each verdict from counts written here, the
p-values against scipy's Fisher test, and the page block filled from the runs."""

from __future__ import annotations

import pytest
from eval_fakes import fake
from scipy.stats import fisher_exact

from remobot_ros.errors import ConfigError
from remobot_ros.eval import records
from remobot_ros.eval.claims import (
    CLAIMS,
    NO_RUNS,
    NOT_REPRODUCED,
    NOT_SIGNIFICANT,
    REPRODUCED,
    claims_table,
)
from remobot_ros.eval.docs_tables import fill

TASKS = ("table_uncover", "gap_cover", "curtain_open")
STAGES = {"table_uncover": 3, "gap_cover": 3, "curtain_open": 3}


def _run(task, method, success, n=40, **config):
    counts = (n,) * (STAGES[task] - 1) + (success,)
    return fake(task, method, counts, n=n, **config)


def _write(root, runs):
    for i, r in enumerate(runs):
        records.write_json_atomic(root / f"run{i}" / "result.json", r)
    return root


def _rows(text):
    """{claim text: [task cells..., overall]} of a claims table."""
    rows = {}
    for line in text.splitlines()[2:]:
        if not line.startswith("| "):
            break
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        rows[cells[0]] = cells[1:]
    return rows


def _p(a, b, n=40):
    return fisher_exact([[a, n - a], [b, n - b]], alternative="two-sided").pvalue


def test_each_kind_of_verdict_follows_the_counts(tmp_path):
    runs = []
    for t in TASKS:
        runs.append(_run(t, "remobot", 36))
    runs += [
        _run("table_uncover", "no_traj", 20),  # a significant drop
        _run("gap_cover", "no_traj", 33),  # a drop 40 trials cannot see
        _run("curtain_open", "no_traj", 38),  # the other way round
        _run("table_uncover", "dtw", 36),  # a tie
    ]
    rows = _rows(claims_table(_write(tmp_path, runs), tasks=TASKS))
    no_traj = rows[CLAIMS[0].text]
    assert no_traj[0] == f"{REPRODUCED}: 36/40 vs 20/40, p {_p(36, 20):.2g}"
    assert _p(36, 20) < 0.05
    assert no_traj[1].startswith(f"{NOT_SIGNIFICANT}: 36/40 vs 33/40")
    assert no_traj[2].startswith(f"{NOT_REPRODUCED}: 36/40 vs 38/40")
    assert no_traj[3] == f"{NOT_REPRODUCED} (1 of 3 tasks)"
    dtw = rows[CLAIMS[3].text]
    assert dtw[0].startswith(f"{NOT_REPRODUCED}: 36/40 vs 36/40, p 1")
    assert dtw[1:3] == [NO_RUNS, NO_RUNS]
    assert dtw[3] == f"{NO_RUNS} yet (1 of 3 tasks run)"


def test_a_claim_reproduced_on_every_task_holds(tmp_path):
    runs = [_run(t, "remobot", 38) for t in TASKS]
    runs += [_run(t, "state_only", 20) for t in TASKS]
    rows = _rows(claims_table(_write(tmp_path, runs), tasks=TASKS))
    assert rows[CLAIMS[2].text][-1] == REPRODUCED


def test_kl_data_efficiency_and_variations(tmp_path):
    t = "gap_cover"
    runs = [
        _run(t, "remobot", 30),
        _run(t, "remobot", 30, l=3),  # a tie with K=10, L=5 keeps it the best
        _run(t, "remobot", 20, k=5),
        _run(t, "remobot", 25, k=5, l=3),
        _run(t, "remobot", 29, variation="size"),
        _run(t, "remobot", 28, variation="material"),
        _run(t, "remobot", 10, variation="position"),  # a significant difference
    ]
    rows = _rows(claims_table(_write(tmp_path, runs), tasks=(t,)))
    kl = rows[CLAIMS[4].text][0]
    assert kl.startswith(f"{REPRODUCED}: K=10,L=5 30/40; K=10,L=3 30/40 (p 1)")
    assert f"K=5,L=5 20/40 (p {_p(30, 20):.2g})" in kl
    efficiency = rows[CLAIMS[5].text][0]
    assert efficiency == f"{REPRODUCED}: 20 demos: 30/40 (75%)"  # the 75 % threshold, met
    variations = rows[CLAIMS[6].text][0]
    assert variations.startswith(f"{NOT_REPRODUCED}: default 30/40; size 29/40 (p 1)")
    assert f"position 10/40 (p {_p(10, 30):.2g})" in variations


def test_a_threshold_missed_and_an_unfinished_run_are_said(tmp_path):
    t = "table_uncover"
    unfinished = _run(t, "remobot", 10, n=20, demos=15)
    unfinished["complete"] = False
    runs = [_run(t, "remobot", 40), unfinished]
    text = claims_table(_write(tmp_path, runs), tasks=(t,))
    assert _rows(text)[CLAIMS[5].text][0] == f"{NOT_REPRODUCED}: 15 demos: 10/20† (50%)"
    assert "†: a run not finished" in text


def test_runs_of_another_seed_are_not_used(tmp_path):
    runs = [_run("gap_cover", "remobot", 40), _run("gap_cover", "dtw", 10, seed=1)]
    rows = _rows(claims_table(_write(tmp_path, runs), tasks=("gap_cover",)))
    assert rows[CLAIMS[3].text][0] == NO_RUNS


def test_claims_are_read_on_one_encoder(tmp_path):
    """The encoders sweep puts a BYOL run at ReMoBot's main cell (the folder sorts after
    the thumbnail's): the claims stay on the thumbnail's runs unless told otherwise."""
    t = "curtain_open"
    runs = [
        _run(t, "remobot", 38),
        _run(t, "remobot", 30, encoder="byol"),
        _run(t, "state_only", 29),
    ]
    root = _write(tmp_path, runs)
    state_only = CLAIMS[2].text
    assert _rows(claims_table(root, tasks=(t,)))[state_only][0] == (
        f"{REPRODUCED}: 38/40 vs 29/40, p {_p(38, 29):.2g}"
    )
    assert _rows(claims_table(root, tasks=(t,), encoder="byol"))[state_only][0] == NO_RUNS
    page = "<!-- remobot:claims -->\nold\n<!-- /remobot:claims -->\n"
    assert "38/40 vs 29/40" in fill(page, root)


def test_two_runs_at_one_cell_are_an_error_naming_both(tmp_path):
    t = "gap_cover"
    runs = [_run(t, "remobot", 40), _run(t, "remobot", 30, demo_set="human-model")]
    root = _write(tmp_path, runs)
    with pytest.raises(ConfigError, match=r"two runs for one claims cell .*run0.* and .*run1"):
        claims_table(root, tasks=(t,))
    assert _rows(claims_table(root, tasks=(t,), demo_set="human-model"))  # one set: fine


@pytest.mark.parametrize("qualifier", ["", ":human-model"])
def test_the_page_block_is_the_table(tmp_path, qualifier):
    demo_set = qualifier[1:] or "scripted"
    runs = [_run(t, "remobot", 36, demo_set=demo_set) for t in TASKS]
    runs += [_run(t, "state_only", 10, demo_set=demo_set) for t in TASKS]
    root = _write(tmp_path / "res", runs)
    page = f"x\n<!-- remobot:claims{qualifier} -->\nold\n<!-- /remobot:claims{qualifier} -->\n"
    filled = fill(page, root)
    expected = claims_table(root, demo_set=demo_set)
    assert f"<!-- remobot:claims{qualifier} -->\n{expected}\n<!-- /remobot:claims" in filled
    assert _rows(expected)[CLAIMS[2].text][-1] == REPRODUCED
