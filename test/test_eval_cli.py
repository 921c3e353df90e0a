"""``remobot eval`` end to end on the toy world: smoke, multi-run report, sweep, report."""

from __future__ import annotations

import json

from remobot_ros.cli import main
from remobot_ros.eval import records


def test_smoke_run(tmp_path, capsys):
    argv = [
        "eval",
        "--task",
        "table_uncover",
        "--method",
        "remobot",
        "--smoke",
        "--env",
        "toy",
        "--demos",
        "6",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "| Table Uncover | Approach | Grasp | Uncover |" in out
    (result,) = tmp_path.rglob("result.json")
    data = records.read_json(result)
    assert len(data["trials"]) == 2
    assert data["complete"]
    lines = (result.parent / "trials.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["index"] for x in lines) == [0, 1]


def test_several_methods_write_a_report_then_report_rebuilds_it(tmp_path, capsys):
    argv = [
        "eval",
        "--task",
        "gap_cover,curtain_open",
        "--method",
        "remobot,state_only",
        "--env",
        "toy",
        "--trials",
        "2",
        "--demos",
        "5",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert main(argv) == 0
    report = tmp_path / "report.md"
    first = report.read_text()
    assert "| Gap Cover |" in first
    assert "| Curtain Open |" in first
    assert (tmp_path / "success.png").read_bytes()[:4] == b"\x89PNG"
    report.unlink()
    capsys.readouterr()
    assert main(["eval", "report", str(tmp_path), "--demos", "5", "--no-plot"]) == 0
    assert report.read_text() == first
    assert main(["eval", "report", str(tmp_path), "--demos", "7"]) == 2  # nothing matches


def test_sweep_demos(tmp_path):
    argv = [
        "eval",
        "sweep",
        "--kind",
        "demos",
        "--task",
        "table_uncover",
        "--method",
        "state_only",
        "--env",
        "toy",
        "--trials",
        "2",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert main(argv) == 0
    table = (tmp_path / "sweeps" / "demos.md").read_text().splitlines()
    assert table[0] == "| Task | 1 demo | 5 demos | 10 demos | 15 demos | 20 demos |"
    assert (tmp_path / "sweeps" / "demos.png").read_bytes()[:4] == b"\x89PNG"
    cells = records.read_json(tmp_path / "sweeps" / "demos.json")["cells"]
    assert [c["config"]["demos"] for c in cells] == [1, 5, 10, 15, 20]


def test_report_over_sweeps_shows_the_papers_settings(tmp_path, capsys):
    """Five runs of one task and method (a sweep): report picks the 20-demo one and says so."""
    test_sweep_demos(tmp_path)
    capsys.readouterr()
    assert main(["eval", "report", str(tmp_path), "--no-plot"]) == 0
    captured = capsys.readouterr()
    assert "several runs per task and method" in captured.err
    assert "demos 20" in captured.err
    runs = [line for line in (tmp_path / "report.md").read_text().splitlines() if "`" in line]
    assert runs == ["- `table_uncover/state_only/default-k10-l5-d20-s0`"]


def test_bad_flags_give_a_clear_error(tmp_path, capsys):
    assert main(["eval", "--task", "fold", "--env", "toy", "--out", str(tmp_path)]) == 2
    assert "unknown task 'fold'" in capsys.readouterr().err
    assert main(["eval", "--method", "act_chunker", "--env", "toy", "--out", str(tmp_path)]) == 2
