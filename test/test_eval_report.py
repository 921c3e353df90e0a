"""Tables in the paper's form, the JSON comparison, sweep tables and PNG figures."""

from __future__ import annotations

import pytest
from eval_fakes import fake
from PIL import Image

from remobot_ros.errors import ConfigError
from remobot_ros.eval import records
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.plots import plot_data_efficiency, plot_success
from remobot_ros.eval.report import (
    collect,
    comparison,
    run_table,
    stage_table,
    success_table,
    write_report,
)
from remobot_ros.eval.stats import fisher_p
from remobot_ros.eval.sweeps import sweep_configs, sweep_table


def test_success_table_marks_similar_and_best():
    results = [
        fake("table_uncover", "remobot", (40, 38, 36)),
        fake("table_uncover", "vinn", (40, 30, 35)),
        fake("table_uncover", "bc", (39, 10, 5)),
        fake("gap_cover", "remobot", (40, 33, 31)),
        fake("gap_cover", "bc", (40, 20, 15)),
    ]
    lines = success_table(results).splitlines()
    assert lines[0] == "| Task | ReMoBot | VINN | BC |"
    assert lines[1] == "|:---|:---:|:---:|:---:|"
    assert lines[2] == "| Table Uncover | **<ins>36/40</ins>** | **35/40** | 5/40 |"
    assert lines[3] == "| Gap Cover | **<ins>31/40</ins>** | - | 15/40 |"


def test_stage_table_is_per_stage():
    results = [
        fake("curtain_open", "remobot", (20, 16, 9), n=20),
        fake("curtain_open", "bc", (16, 2, 0), n=20),
    ]
    lines = stage_table(results).splitlines()
    assert lines[0] == (
        "| Method | Curtain Open: Approach | Curtain Open: Open | Curtain Open: Pass |"
    )
    # the paper's real-world table: BC's 16/20 approach is bold (p >= 0.05 vs 20/20)
    assert fisher_p(16, 20, 20, 20) >= 0.05
    assert (
        lines[2]
        == "| ReMoBot | **<ins>20/20</ins>** | **<ins>16/20</ins>** | **<ins>9/20</ins>** |"
    )
    assert lines[3] == "| BC | **16/20** | 2/20 | 0/20 |"


def test_comparison_json_and_duplicates():
    results = [fake("gap_cover", "remobot", (40, 33, 31)), fake("gap_cover", "dtw", (40, 20, 15))]
    data = comparison(results)
    entry = data["tasks"]["gap_cover"]["dtw"]
    assert entry["success"] == [15, 40]
    assert entry["fisher_p_vs_reference"] == pytest.approx(fisher_p(15, 40, 31, 40))
    assert entry["similar_to_reference"] is False
    with pytest.raises(ConfigError, match="two runs of gap_cover/dtw"):
        success_table([*results, fake("gap_cover", "dtw", (1, 1, 1), k=5)])


def test_run_table_notes_incomplete_runs():
    result = fake("table_uncover", "state_only", (3, 2, 0), n=3)
    result["complete"] = False
    text = run_table(result)
    assert text.splitlines()[2] == "| State Only | 3/3 | 2/3 | 0/3 |"
    assert "incomplete: 3/3 trials" in text


def test_collect_filters(tmp_path):
    for demos in (5, 20):
        r = fake("gap_cover", "remobot", (4, 3, 2), n=4, demos=demos)
        records.write_json_atomic(tmp_path / f"d{demos}" / "result.json", r)
    assert len(collect(tmp_path)) == 2
    picked = collect(tmp_path, demos=5, variation="default", k=None)
    assert [r["config"]["demos"] for r in picked] == [5]


def test_sweep_tables():
    base = EvalConfig(task="gap_cover", env="toy")
    kl = sweep_configs("kl", base, tasks=["gap_cover"])
    assert [(c.k, c.l) for c in kl] == [(10, 5), (10, 3), (5, 5), (5, 3)]
    results = [
        fake("gap_cover", "remobot", (40, 35, 31), k=10, l=5),
        fake("gap_cover", "remobot", (40, 35, 30), k=10, l=3),
        fake("gap_cover", "remobot", (40, 20, 10), k=5, l=5),
    ]
    lines = sweep_table("kl", results).splitlines()
    assert lines[0] == "| Task | K=10, L=5 | K=10, L=3 | K=5, L=5 | K=5, L=3 |"
    assert lines[2] == "| Gap Cover | **<ins>31/40</ins>** | **30/40** | 10/40 | - |"
    variations = [
        fake("gap_cover", "remobot", (9, 8, 7), n=10, variation=v) for v in ("default", "size")
    ]
    rows = sweep_table("variations", variations).splitlines()
    assert rows[0] == "| Variation | Gap Cover |"
    assert rows[2] == "| Size | **<ins>7/10</ins>** |"
    assert rows[3] == "| Default | **<ins>7/10</ins>** |"
    assert [c.demos for c in sweep_configs("demos", base, tasks=["gap_cover"])] == [
        1,
        5,
        10,
        15,
        20,
    ]


def _png_ok(path, *, min_side=300, max_side=4000):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as img:
        img.verify()
    with Image.open(path) as img:
        w, h = img.size
        assert min_side <= w <= max_side
        assert min_side <= h <= max_side
        colours = img.convert("RGB").getcolors(maxcolors=1 << 20)
        assert colours is None or len(colours) > 20  # not blank


def test_plots_are_valid_pngs(tmp_path):
    counts = {
        "table_uncover": {"remobot": (36, 40), "state_only": (30, 40), "bc": (5, 40)},
        "gap_cover": {"remobot": (31, 40), "state_only": (17, 40), "bc": (15, 40)},
    }
    _png_ok(plot_success(counts, tmp_path / "bars.png"))
    curves = {
        "table_uncover": [(1, 5, 40), (5, 20, 40), (20, 36, 40)],
        "gap_cover": [(1, 2, 40), (20, 31, 40)],
    }
    _png_ok(plot_data_efficiency(curves, tmp_path / "curve.png"))
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary file left behind


def test_write_report(tmp_path):
    results = [
        fake("table_uncover", m, c)
        for m, c in (("remobot", (40, 38, 36)), ("no_traj", (40, 30, 27)))
    ]
    path = write_report(results, tmp_path)
    text = path.read_text()
    assert "| Table Uncover | **<ins>36/40</ins>** | 27/40 |" in text
    assert records.read_json(tmp_path / "report.json")["tasks"]["table_uncover"]["no_traj"]
    _png_ok(tmp_path / "success.png")


def test_unfinished_runs_are_marked_in_every_table(tmp_path):
    done = fake("gap_cover", "remobot", (40, 35, 31))
    running = fake("gap_cover", "bc", (9, 9, 9), n=9, trials=40)
    running["complete"] = False
    row = success_table([done, running]).splitlines()[2]
    assert row == "| Gap Cover | **31/40** | **<ins>9/9†</ins>** |"
    assert "9/9†" in stage_table([done, running])
    path = write_report([done, running], tmp_path, plot=False)
    text = path.read_text()
    assert "†: the run is not finished" in text
    assert "gap_cover/bc` † 9 of 40 trials" in text
    assert "gap_cover/remobot`\n" in text
    assert "†" not in write_report([done], tmp_path, plot=False).read_text()
    sweep = fake("gap_cover", "remobot", (3, 2, 1), n=3, k=10, l=3, trials=40)
    sweep["complete"] = False
    assert "1/3†" in sweep_table("kl", [done, sweep])


def test_best_compares_rates_not_counts():
    """A 20-trial cell at 100 % is as good as a 40-trial one at 100 % (the sweeps mix them)."""
    results = [
        fake("gap_cover", "remobot", (40, 40, 40), k=10, l=5),
        fake("gap_cover", "remobot", (20, 20, 20), n=20, k=10, l=3),
        fake("gap_cover", "remobot", (20, 20, 19), n=20, k=5, l=5),
    ]
    row = sweep_table("kl", results).splitlines()[2]
    assert row == "| Gap Cover | **<ins>40/40</ins>** | **<ins>20/20</ins>** | **19/20** | - |"
    main = [fake("gap_cover", "remobot", (40, 30, 20)), fake("gap_cover", "bc", (20, 15, 11), n=20)]
    assert "| Gap Cover | **20/40** | **<ins>11/20</ins>** |" in success_table(main)
