"""Our runs beside the paper's simulation figures: cells, Fisher marks against scipy,
the paper's table as data, and the page block."""

from __future__ import annotations

from eval_fakes import fake
from scipy.stats import fisher_exact

from remobot_ros.eval import records
from remobot_ros.eval.docs_tables import fill
from remobot_ros.eval.paper import (
    PAPER_SIMULATION,
    paper_count,
    versus_cell,
    versus_paper_table,
)
from remobot_ros.tasks import TASK_NAMES


def _run(task, method, success, n=40, complete=True):
    r = fake(task, method, (n, n, success), n=n)
    r["complete"] = complete
    return r


def _cells(text):
    lines = [ln for ln in text.splitlines() if ln.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split(" | ")]
    return {
        cells[0]: dict(zip(header[1:], cells[1:], strict=True))
        for cells in ([c.strip() for c in ln.strip("|").split(" | ")] for ln in lines[1:])
    }


def test_the_papers_tables_as_data():
    assert set(PAPER_SIMULATION) == set(TASK_NAMES)
    # the baselines' table (VINN, Diffusion, GSR, BAKU, BC, ours) row by row
    rows = {
        "table_uncover": (0, 0, 6, 38, 5, 36),
        "gap_cover": (0, 0, 0, 33, 15, 31),
        "curtain_open": (0, 15, 12, 13, 16, 32),
    }
    for task, row in rows.items():
        got = tuple(
            PAPER_SIMULATION[task][m]
            for m in ("vinn_byol", "diffusion", "gsr", "baku", "bc", "remobot")
        )
        assert got == row
    assert paper_count("gap_cover", "dtw") == (15, 40)
    assert paper_count("gap_cover", "vinn") is None  # our VINN over features is not the paper's


def test_cell_marks_a_significant_difference_either_way():
    for ours, paper in [
        ((40, 40), (36, 40)),
        ((39, 40), (5, 40)),
        ((20, 40), (38, 40)),
        ((6, 40), (0, 40)),
    ]:
        p = fisher_exact([[ours[0], 40 - ours[0]], [paper[0], 40 - paper[0]]]).pvalue
        text = versus_cell(ours, paper, incomplete=False)
        assert text.startswith(f"{ours[0]}/40 · {paper[0]}/40")
        if p >= 0.05:
            assert text == f"{ours[0]}/40 · {paper[0]}/40"
        else:
            assert text.endswith("▲" if ours[0] > paper[0] else "▼")
    assert versus_cell((40, 40), (36, 40), incomplete=False) == "40/40 · 36/40"  # p 0.12
    assert versus_cell((39, 40), (5, 40), incomplete=False).endswith("▲")
    assert versus_cell(None, (5, 40), incomplete=False) == "- · 5/40"
    assert versus_cell((3, 6), None, incomplete=True) == "3/6† · -"


def test_table_has_the_methods_with_runs_and_every_task():
    runs = [
        _run("table_uncover", "remobot", 40),
        _run("table_uncover", "bc", 20),
        _run("gap_cover", "remobot", 10, n=12, complete=False),
    ]
    cells = _cells(versus_paper_table(runs))
    assert list(cells) == ["Table Uncover", "Gap Cover", "Curtain Open"]
    assert list(cells["Table Uncover"]) == ["ReMoBot", "BC"]
    assert cells["Table Uncover"]["BC"] == "20/40 · 5/40 ▲"
    assert cells["Gap Cover"]["ReMoBot"] == "10/12† · 31/40"
    assert cells["Gap Cover"]["BC"] == "- · 15/40"
    assert cells["Curtain Open"]["ReMoBot"] == "- · 32/40"


def test_page_block_filled_from_the_runs(tmp_path):
    for i, r in enumerate(
        [_run("curtain_open", "remobot", 35), _run("curtain_open", "state_only", 13)]
    ):
        records.write_json_atomic(tmp_path / f"run{i}" / "result.json", r)
    page = "x\n<!-- remobot:versus-paper -->\nold\n<!-- /remobot:versus-paper -->\n"
    out = fill(page, tmp_path)
    cells = _cells(out)
    assert cells["Curtain Open"] == {"ReMoBot": "35/40 · 32/40", "State Only": "13/40 · 26/40 ▼"}
    assert "old" not in out
    empty = fill(page, tmp_path / "none")
    assert "No runs yet" in empty
