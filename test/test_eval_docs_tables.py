"""``remobot eval report --into``: a page's marked blocks equal the tables of the runs."""

from __future__ import annotations

from pathlib import Path

import pytest
from eval_fakes import fake

from remobot_ros.cli import main
from remobot_ros.errors import ConfigError
from remobot_ros.eval import records
from remobot_ros.eval.docs_tables import block_text, fill, fill_file
from remobot_ros.eval.report import success_table

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def root(tmp_path):
    runs = [
        fake("gap_cover", "remobot", (40, 35, 31)),
        fake("gap_cover", "bc", (40, 20, 15)),
        fake("gap_cover", "remobot", (30, 20, 10), demos=5),  # a sweep cell
        fake("gap_cover", "remobot", (40, 30, 25), k=5, l=3),  # another
    ]
    for i, r in enumerate(runs):
        records.write_json_atomic(tmp_path / "res" / f"run{i}" / "result.json", r)
    return tmp_path / "res"


PAGE = """# Results
intro
<!-- remobot:success -->
stale table
<!-- /remobot:success -->
middle
<!-- remobot:sweep-demos -->
<!-- /remobot:sweep-demos -->
<!-- remobot:sweep-variations -->
x
<!-- /remobot:sweep-variations -->
end
"""


def test_blocks_are_replaced_with_the_runs_tables(root):
    text = fill(PAGE, root)
    main_runs = list(map(records.read_json, sorted(root.rglob("result.json"))))[:2]
    assert success_table(main_runs) in text
    assert "stale table" not in text
    assert "| Task | 1 demo | 5 demos | 10 demos | 15 demos | 20 demos |" in text
    assert "| Gap Cover | - | 10/40 | - | - | <ins>31/40</ins> |" in text  # demos 5 and 20
    assert "*Not run yet*: `remobot eval sweep --kind variations" not in text  # default ran
    assert text.startswith("# Results\nintro\n<!-- remobot:success -->\n")
    assert text.endswith("<!-- /remobot:sweep-variations -->\nend\n")
    assert fill(text, root) == text  # idempotent


def test_missing_runs_and_bad_markers(root, tmp_path):
    assert block_text("sweep-kl", tmp_path / "empty").startswith("*Not run yet*")
    assert block_text("success", tmp_path / "empty").startswith("*No runs yet*")
    with pytest.raises(ConfigError, match="unknown results block 'succes'"):
        fill("<!-- remobot:succes -->\n<!-- /remobot:succes -->", root)
    with pytest.raises(ConfigError, match="no closing marker"):
        fill("<!-- remobot:success -->\nno end", root)
    page = tmp_path / "page.md"
    page.write_text("<!-- remobot:success -->\n<!-- /remobot:succes -->\n")
    with pytest.raises(ConfigError):
        fill_file(page, root)
    assert page.read_text() == "<!-- remobot:success -->\n<!-- /remobot:succes -->\n"


def test_cli_fills_the_page(root, tmp_path, capsys):
    page = tmp_path / "results.md"
    page.write_text(PAGE)
    argv = ["eval", "report", str(root), "--demos", "20", "--k", "10", "--l", "5"]
    assert main([*argv, "--no-plot", "--into", str(page)]) == 0
    assert "tables updated" in capsys.readouterr().out
    assert "stale table" not in page.read_text()
    assert main([*argv, "--no-plot", "--into", str(page)]) == 0
    assert "tables already current" in capsys.readouterr().out


@pytest.mark.parametrize("page", ["docs/results.md", "README.md"])
def test_pages_match_the_committed_runs(page):
    """The pages show exactly the tables of results/sim (regenerate with
    `remobot eval report results/sim --variation default --demos 20 --k 10 --l 5 --seed 0
    --into PAGE`)."""
    text = (REPO / page).read_text(encoding="utf-8")
    assert "<!-- remobot:success -->" in text
    assert fill(text, REPO / "results" / "sim") == text, f"regenerate the tables of {page}"
