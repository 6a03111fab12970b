"""The report shows every outcome and the detour, compares every sonar with the one the file
lists first on collisions and on failures, with honest intervals, and draws a sample run on a
map where the sonars' outcomes differ; the store opens only existing campaigns for reading."""

from __future__ import annotations

import json

import pytest

from fewbeam._config import ConfigError
from fewbeam.campaign.experiments import load_experiment
from fewbeam.campaign.report import choose_sample_map, write_report
from fewbeam.campaign.runner import campaign_config, run_campaign
from fewbeam.campaign.store import COLUMNS, Store

REVERSED = """
name = "reversed"
runs = 2
sonars = ["three", "single"]
policies = ["auto", "never-avoid"]
[world]
n_obstacles = 3
"""


def test_the_report_compares_every_sonar_with_the_first_in_file_order(tmp_path):
    path = tmp_path / "reversed.toml"
    path.write_text(REVERSED)
    run_campaign([load_experiment(str(path))], tmp_path / "r", progress=False)
    report = write_report(tmp_path / "r").read_text()
    assert ("| setting | vehicle | collisions [95 % CI] | left the area | timeout | "
            "failures [95 % CI] | mean detour (m) | collisions vs three (auto): p; ratio "
            "[95 % CI] | failures vs three (auto): p; ratio [95 % CI] |") in report
    assert "Compared with three (auto): single (auto)." in report
    rows = [line for line in report.splitlines() if line.startswith("| ")][1:]
    assert [row.split(" | ")[1] for row in rows] == ["three (auto)", "single (auto)",
                                                     "never-avoid"]
    assert rows[0].startswith("| base (2 maps) | three (auto) |")
    assert rows[0].endswith("| (reference) | (reference) |")


COMBOS = (("single", "auto"), ("three", "auto"), ("three-fan", "auto"))


def _synthetic_campaign(directory, outcomes: dict[tuple[str, str], dict[int, str]], maps: int,
                        *, path_m: float = 100.0):
    """A store holding `maps` maps of a one-setting experiment of the three presets; every run
    reaches the goal with a path of `path_m` metres but where `outcomes` says otherwise."""
    experiment = load_experiment({"name": "tiny", "runs": maps, "policies": ["auto"]})
    with Store(directory) as store:
        store.bind(campaign_config([experiment], None), version="test", seed=0)
        rows = []
        for m in range(maps):
            for combo in COMBOS:
                outcome = outcomes.get(combo, {}).get(m, "goal")
                rows.append(("tiny", 0, "base", m, *combo, outcome, 40.0, path_m,
                             -0.1 if outcome == "collision" else 2.0, 1, 80, "[None, 41.25]"))
        store.insert(rows)


def _rows(directory) -> dict[str, list[str]]:
    """The report's table rows by vehicle, as their cells."""
    report = write_report(directory).read_text()
    rows = [line[2:-2].split(" | ") for line in report.splitlines()
            if line.startswith("| ") and "(auto)" in line and "vs single" not in line]
    return {cells[1]: cells for cells in rows}


def test_the_report_shows_every_outcome_the_detour_and_failures_with_their_own_test(tmp_path):
    # single collides on maps 0-5; three-fan never collides but leaves the area there and
    # times out on map 6; three collides on map 0 only
    _synthetic_campaign(tmp_path, {
        ("single", "auto"): {m: "collision" for m in range(6)},
        ("three", "auto"): {0: "collision"},
        ("three-fan", "auto"): {**{m: "left_area" for m in range(6)}, 6: "timeout"}},
        20, path_m=104.5)
    rows = _rows(tmp_path)
    single, three, fan = rows["single (auto)"], rows["three (auto)"], rows["three-fan (auto)"]
    assert single[:7] == ["base (20 maps)", "single (auto)", "6 [2.4, 10.9]", "0", "0",
                          "6 [2.4, 10.9]", "4.5"]
    assert single[7:] == ["(reference)", "(reference)"]
    # collisions: three-fan 0 vs single's 6 (p = 2/2⁶); failures: 6 each, on the same maps
    assert fan[2:7] == ["0 [0.0, 3.4]", "6", "1", "6 [2.4, 10.9]", "4.5"]
    assert fan[7].startswith("0.031 (0 vs 6); 0 [0, ")
    assert fan[8].startswith("1 (0 vs 0); 1 [")
    assert three[7].startswith("0.062 (0 vs 5); 0.17 [") and three[8] == three[7]


def test_one_collision_of_each_on_the_same_map_gets_an_interval_not_one_one_one(tmp_path):
    _synthetic_campaign(tmp_path, {c: {0: "collision"} for c in COMBOS}, 100)
    three = _rows(tmp_path)["three (auto)"]
    assert three[7] == three[8] == "1 (0 vs 0); 1 [0.21, 4.8]"


def test_no_collisions_at_all_say_so_instead_of_a_ratio(tmp_path):
    _synthetic_campaign(tmp_path, {}, 10)
    three = _rows(tmp_path)["three (auto)"]
    assert three[7:] == ["1 (0 vs 0); – (no collisions)", "1 (0 vs 0); – (no failures)"]


def test_no_run_to_the_goal_has_no_detour(tmp_path):
    _synthetic_campaign(tmp_path, {("three", "auto"): {m: "timeout" for m in range(4)}}, 4)
    rows = _rows(tmp_path)
    assert rows["three (auto)"][4:7] == ["4", "0 [0.0, 2.4]", "–"]
    assert rows["single (auto)"][6] == "0.0"


def test_the_sample_map_is_the_first_where_a_sonar_ends_differently_from_the_first(tmp_path):
    reference, others = COMBOS[0], list(COMBOS[1:])
    _synthetic_campaign(tmp_path / "alike", {c: {1: "collision"} for c in COMBOS}, 6)
    with Store(tmp_path / "alike", create=False) as store:
        assert choose_sample_map(store, "tiny", 0, reference, others) == (
            0, False, "map 0, since on no stored map did single (auto) end differently from "
                      "three (auto) or three-fan (auto)")
        assert choose_sample_map(store, "tiny", 1, reference, others) is None   # not stored
    _synthetic_campaign(tmp_path / "differ", {
        ("single", "auto"): {1: "collision", 4: "collision"},
        ("three", "auto"): {1: "collision", 4: "collision"},
        ("three-fan", "auto"): {1: "collision", 3: "left_area", 4: "collision"}}, 6)
    with Store(tmp_path / "differ", create=False) as store:
        assert choose_sample_map(store, "tiny", 0, reference, others) == (
            3, True, "the first on which single (auto) ended differently from three-fan (auto)")
        assert choose_sample_map(store, "tiny", 0, reference, others[:1]).map_id == 0


def test_the_density_report_draws_fig10_and_a_sample_run(tmp_path):
    small = {"name": "density", "runs": 3, "vary": {"world.n_obstacles": [3, 10]}}
    run_campaign([load_experiment(small)], tmp_path, progress=False)
    report = write_report(tmp_path).read_text()
    assert (tmp_path / "fig10-density.png").stat().st_size > 10_000
    assert (tmp_path / "fig6-sample-run.png").stat().st_size > 10_000
    caption = next(line for line in report.splitlines() if line.startswith("A sample run"))
    assert "of the 3 maps of the 10-obstacle setting" in caption
    for vehicle in ("single (auto)", "three (auto)", "three-fan (auto)", "never-avoid",
                    "oracle"):
        assert vehicle + ": " in caption
    assert "(stored:" not in caption            # the re-run episodes are the stored ones


def test_export_writes_detection_ranges_as_json_numbers(tmp_path):
    _synthetic_campaign(tmp_path, {}, 2)
    with Store(tmp_path, create=False) as store:
        lines = store.export_csv(tmp_path / "out.csv").read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)
    assert lines[1].endswith(',"[null, 41.25]"')
    assert json.loads(lines[1].split(",", len(COLUMNS) - 1)[-1].strip('"')) == [None, 41.25]
    assert not list(tmp_path.glob(".*partial"))


@pytest.mark.parametrize("make", ["nothing", "empty dir", "file"])
def test_reading_a_campaign_creates_nothing_where_there_is_none(tmp_path, make):
    target = tmp_path / "runs"
    if make == "empty dir":
        target.mkdir()
    elif make == "file":
        target.write_text("")
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(ConfigError, match=r"no such directory|holds no campaign|is a file"):
        Store(target, create=False)
    with pytest.raises(ConfigError):
        write_report(target)
    assert sorted(tmp_path.rglob("*")) == before
