"""Point 8 of issue 11, reports never cost a run: the statistics and figures hold for every
success count 0..n, n in 1..40, and a figure that fails is reported while the tables are
still written."""

from __future__ import annotations

import logging

import pytest
from eval_fakes import fake
from PIL import Image

from remobot_ros.cli import main
from remobot_ros.eval import plots, records
from remobot_ros.eval.plots import plot_data_efficiency, plot_success
from remobot_ros.eval.report import write_report
from remobot_ros.eval.stats import error_bar, fisher_p, wilson_interval
from remobot_ros.eval.sweeps import write_sweep_report

COUNTS = [(s, n) for n in range(1, 41) for s in range(n + 1)]  # 860 (successes, trials)


def test_wilson_intervals_lie_in_0_1_and_contain_the_rate_for_every_count():
    for s, n in COUNTS:
        low, high = wilson_interval(s, n)
        assert 0.0 <= low <= s / n <= high <= 1.0, (s, n, low, high)
        below, above = error_bar(s, n)
        assert below >= 0.0, (s, n)
        assert above >= 0.0, (s, n)
        assert s / n - below == pytest.approx(low, abs=1e-12)
        assert s / n + above == pytest.approx(high, abs=1e-12)


def test_the_bound_that_broke_a_10_of_10_report_is_exactly_1():
    assert wilson_interval(10, 10)[1] == 1.0  # 0.9999999999999999 before the fix
    assert error_bar(10, 10)[1] == 0.0
    assert wilson_interval(0, 10)[0] == 0.0


def test_fisher_p_is_a_probability_and_1_for_equal_counts():
    for s, n in COUNTS[::7]:
        assert fisher_p(s, n, s, n) == pytest.approx(1.0)
        for other in (0, n // 2, n):
            assert 0.0 <= fisher_p(s, n, other, n) <= 1.0


def _png(path) -> tuple[int, int]:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as img:
        img.verify()
    with Image.open(path) as img:
        return img.size


def test_the_bars_draw_for_every_success_count(tmp_path):
    """A figure per n with a bar for every s in 0..n: the smallest runs, the 10 trials of
    the report that broke, 40 and its neighbour (every count's error bar is checked
    without drawing above; drawing all 40 figures took 40 s of the suite)."""
    for n in (1, 2, 3, 10, 20, 39, 40):
        counts = {"table_uncover": {f"s{s}": (s, n) for s in range(n + 1)}}
        width, height = _png(plot_success(counts, tmp_path / f"bars_{n}.png"))
        assert width > 100
        assert height > 100


def test_the_data_efficiency_bands_draw_for_every_success_count(tmp_path):
    for n in (1, 2, 10, 40):
        curves = {"gap_cover": [(d, s, n) for d, s in enumerate(range(n + 1), start=1)]}
        _png(plot_data_efficiency(curves, tmp_path / f"demos_{n}.png"))


def test_a_perfect_run_of_10_trials_gets_its_report_and_figure(tmp_path):
    """The failure of the issue: `remobot eval --trials 10` on a task that scored 10/10."""
    results = [
        fake("table_uncover", "remobot", (10, 10, 10), n=10),
        fake("table_uncover", "bc", (10, 9, 4), n=10),
    ]
    path = write_report(results, tmp_path)
    assert "10/10" in path.read_text()
    _png(tmp_path / "success.png")


def _broken(*_args, **_kwargs):
    raise ValueError("'yerr' must not contain negative values")


def test_a_failing_figure_is_reported_and_the_tables_are_still_written(
    tmp_path, monkeypatch, caplog
):
    monkeypatch.setattr(plots, "plot_success", _broken)
    results = [fake("gap_cover", "remobot", (40, 35, 31)), fake("gap_cover", "bc", (40, 20, 15))]
    with caplog.at_level(logging.ERROR):
        path = write_report(results, tmp_path)
    text = path.read_text()
    assert "| Gap Cover | **<ins>31/40</ins>** | 15/40 |" in text
    assert "Figure `success.png` was not drawn (ValueError: 'yerr' must not" in text
    assert records.read_json(tmp_path / "report.json")["tasks"]["gap_cover"]["bc"]
    assert not (tmp_path / "success.png").exists()
    assert not list(tmp_path.glob(".*tmp*"))
    assert "figure" in caplog.text
    assert "not drawn" in caplog.text


def test_a_failing_sweep_figure_keeps_the_sweep_table(tmp_path, monkeypatch):
    monkeypatch.setattr(plots, "plot_data_efficiency", _broken)
    results = [fake("gap_cover", "remobot", (5, 4, 3), n=5, demos=d) for d in (1, 5)]
    text = write_sweep_report("demos", results, tmp_path).read_text()
    assert "3/5" in text
    assert "Figure `demos.png` was not drawn" in text


def test_eval_report_exits_0_with_the_tables_when_the_figure_fails(tmp_path, monkeypatch, capsys):
    for method, counts in (("remobot", (10, 10, 10)), ("state_only", (10, 8, 7))):
        result = fake("table_uncover", method, counts, n=10)
        records.write_json_atomic(tmp_path / "table_uncover" / method / "result.json", result)
    monkeypatch.setattr(plots, "plot_success", _broken)
    assert main(["eval", "report", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "**<ins>10/10</ins>**" in out
    assert "was not drawn" in out
