"""The encoders sweep: ReMoBot on the thumbnail and on BYOL, default/material/position;
its runs have their own folders, its table compares each BYOL cell with the thumbnail
of the same task and variation (Fisher, against scipy), and the main table ignores it."""

from __future__ import annotations

from eval_fakes import fake
from scipy.stats import fisher_exact

from remobot_ros.eval import records
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.docs_tables import fill
from remobot_ros.eval.sweeps import sweep_configs, sweep_table


def test_cells_and_their_folders(tmp_path):
    base = EvalConfig(env="toy", out=str(tmp_path))
    cells = sweep_configs("encoders", base, tasks=["gap_cover"])
    assert [(c.variation, c.encoder) for c in cells] == [
        (v, e) for v in ("default", "material", "position") for e in ("thumbnail", "byol")
    ]
    names = [c.run_name for c in cells]
    assert len(set(names)) == len(names)
    assert names[0] == "gap_cover/remobot/default-k10-l5-d20-s0"  # the main table's run
    assert names[1] == "gap_cover/remobot/default-k10-l5-d20-s0-byol"
    human = EvalConfig(encoder="byol", demo_set="human-model")
    assert human.run_name.endswith("-d20-s0-byol-human-model")


def _run(task, success, variation="default", encoder="thumbnail", method="remobot"):
    return fake(task, method, (40, 40, success), variation=variation, encoder=encoder)


def _p(a, b):
    return fisher_exact([[a, 40 - a], [b, 40 - b]]).pvalue


def test_table_bolds_byol_like_the_thumbnail():
    runs = [
        _run("table_uncover", 40),
        _run("table_uncover", 30, encoder="byol"),  # p 0.001: not bold
        _run("table_uncover", 20, variation="material"),
        _run("table_uncover", 22, variation="material", encoder="byol"),  # tie: bold
    ]
    assert _p(40, 30) < 0.05 < _p(20, 22)
    lines = sweep_table("encoders", runs).splitlines()
    assert lines[0] == "| Task | Variation | thumbnail | byol |"
    assert lines[2] == "| Table Uncover | Default | **<ins>40/40</ins>** | 30/40 |"
    assert lines[3] == "| Table Uncover | Material | **20/40** | **<ins>22/40</ins>** |"
    assert len(lines) == 4  # no position runs: no row


def test_main_table_and_block_keep_the_encoders_apart(tmp_path):
    runs = [
        _run("gap_cover", 40),
        _run("gap_cover", 12, encoder="byol"),
        _run("gap_cover", 30, method="bc"),
    ]
    for i, r in enumerate(runs):
        records.write_json_atomic(tmp_path / f"r{i}" / "result.json", r)
    page = (
        "<!-- remobot:success -->\n<!-- /remobot:success -->\n"
        "<!-- remobot:sweep-encoders -->\n<!-- /remobot:sweep-encoders -->\n"
    )
    out = fill(page, tmp_path)
    assert "| Gap Cover | **<ins>40/40</ins>** | 30/40 |" in out  # the thumbnail's run only
    assert "| Gap Cover | Default | **<ins>40/40</ins>** | 12/40 |" in out


def test_report_shows_the_thumbnail_beside_other_encoders_runs(tmp_path, capsys):
    from remobot_ros.cli import main

    for i, r in enumerate([_run("gap_cover", 40), _run("gap_cover", 12, encoder="byol")]):
        records.write_json_atomic(tmp_path / f"r{i}" / "result.json", r)
    assert main(["eval", "report", str(tmp_path), "--no-plot", "--demos", "20"]) == 0
    assert "| Gap Cover | **<ins>40/40</ins>** |" in capsys.readouterr().out
    assert main(["eval", "report", str(tmp_path), "--no-plot", "--encoder", "byol"]) == 0
    assert "| Gap Cover | **<ins>12/40</ins>** |" in capsys.readouterr().out
