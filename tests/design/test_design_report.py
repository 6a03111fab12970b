"""`fewbeam design` end to end on a tiny spec: the search, the fresh maps, the report.

(src/fewbeam/design/report.py; named apart from tests/campaign/test_report.py, since pytest
needs basenames unique across tests/.)
"""

from __future__ import annotations

import re

from fewbeam.cli import main
from fewbeam.design.report import picks_for_fresh, verdict_lines
from fewbeam.design.search import Evaluation

TINY = """
name = "tiny-report"
maps = 3
candidates = 4
population = 4
fresh_maps = 4
compare = ["single", "three"]
[space]
beams = [1, 3]
azimuth_deg = [10.0, 20.0]
azimuth_step_deg = 10.0
horizontal_width_deg = [10.0, 20.0]
vertical_width_deg = 10.0
width_step_deg = 10.0
[world]
n_obstacles = 8
"""


def test_design_command_writes_the_report_with_the_front_on_fresh_maps(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    out = tmp_path / "out"
    assert main(["design", str(spec), "--out", str(out), "--workers", "1"]) == 0
    assert "report:" in capsys.readouterr().out
    text = (out / "report.md").read_text()
    for heading in ("## The front", "## On fresh maps", "## What the extra beams buy"):
        assert heading in text
    assert (out / "pareto.png").stat().st_size > 0
    assert (out / "layout-F1.png").stat().st_size > 0
    assert (out / "fresh" / "report.md").is_file()
    rows = [line for line in text.splitlines() if line.startswith("| ")
            and re.match(r"\| (single|three|F\d)", line)]
    fresh = [r for r in rows if "per 1000" not in r and "p = " in r or "(reference)" in r]
    assert any(r.startswith("| three |") for r in fresh)
    assert "layout of at most three beams" in text or "layouts of at most" in text
    assert "beams** (" in text or "Only one beam count" in text
    # a rerun of the finished search runs nothing and writes the same report
    before = text
    assert main(["design", str(spec), "--out", str(out), "--workers", "1"]) == 0
    after = (out / "report.md").read_text()
    strip = re.compile(r"\d+ s in all")
    assert strip.sub("", after) == strip.sub("", before)


def test_a_bad_spec_is_refused_with_status_2_naming_the_key(tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text('name = "x"\n[space]\nbeams = [5, 2]\n')
    assert main(["design", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "space.beams" in err and "inverted bounds" in err
    assert not (tmp_path / "o").exists()


def _point(key, beams, cost, failures):
    return (key, {"beams": [{}] * beams}, float(cost), Evaluation(key, 100, failures, 0, 0))


def test_the_fresh_maps_rerun_a_spread_of_the_front_and_the_best_of_each_missing_count():
    front = [_point(str(i), 1 + i % 3, i, 10 - i) for i in range(10)]
    others = [_point("x", 5, 5, 7), _point("y", 5, 5, 3), _point("z", 5, 4, 3)]

    class R:
        pass

    r = R()
    r.front, r.points = front, front + others
    picks = picks_for_fresh(r, 4)
    names = [p.key for p in picks]
    assert names[:4] == ["0", "3", "6", "9"]                # spread over the front, ends kept
    assert [p.why for p in picks[:4]] == ["front"] * 4
    # counts the picked front lacks: the best of each (5 beams: fewest failures, then cost)
    assert names[4:] == ["7", "8", "z"]
    assert picks[-1].why == "best of 5 beams" and picks[-1].name == "B5 (5 beams)"


def test_the_verdict_says_no_when_nothing_beats_the_reference():
    class Fresh:
        counts = {}

    assert verdict_lines([], Fresh(), "three") == [
        "**No** re-run layout of at most three beams beats three significantly on the fresh "
        "maps (McNemar, p < 0.05)."]
