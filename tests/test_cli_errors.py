"""Issue #14: what a new user meets.  Every bad input is refused before any work starts, with
exit status 2, no traceback, a message in the user's own terms, and nothing left behind."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from fewbeam.cli import build_parser, main

TINY = """
name = "tiny"
runs = 2
sonars = ["single"]
policies = ["auto", "never-avoid"]
[world]
n_obstacles = 3
"""

SONAR = """name = "wide"
frequency_hz = 200000.0
source_level_db = 205.0
pulse_length_s = 0.0005
ping_interval_s = 0.5
max_range_m = 100.0
"""


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture()
def refused(tmp_path, capsys, monkeypatch):
    """Run the command in tmp_path; return its stderr after checking it was refused cleanly."""
    monkeypatch.chdir(tmp_path)

    def run(*argv: str) -> str:
        capsys.readouterr()
        before = _tree(tmp_path)
        try:
            code = main(list(argv))
        except SystemExit as exit_:          # argparse refuses its own way, also with status 2
            code = exit_.code
        err = capsys.readouterr().err
        assert code == 2, err
        assert "Traceback" not in err
        assert _tree(tmp_path) == before, "a refused command left something behind"
        return err.strip().splitlines()[-1]

    return run


@pytest.fixture()
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


# -- runs ----------------------------------------------------------------------------------

@pytest.mark.parametrize("runs", ["0", "-3"])
def test_runs_must_be_positive(refused, runs):
    assert refused("reproduce", "density", "--runs", runs, "--out", "r") == (
        f"fewbeam reproduce: error: argument --runs: {runs} is not a whole number ≥ 1")


def test_an_absurd_runs_option_is_refused(refused):
    err = refused("reproduce", "density", "--runs", "100000000000", "--out", "r")
    assert err.startswith("fewbeam: error: --runs 100000000000 asks for 5e+12 episodes "
                          "(density: 10 setting(s) × 100000000000 maps × 5 vehicles); stored at "
                          "≥ 100 B each they need ≥ 500 TB, more than SQLite's limit of ")


def test_an_absurd_runs_in_a_file_is_refused_naming_the_file(refused, tmp_path):
    (tmp_path / "huge.toml").write_text(TINY.replace("runs = 2", "runs = 10000000000000"))
    err = refused("run", "huge.toml", "--out", "r")
    assert err.startswith("fewbeam: error: huge.toml: runs = 10000000000000 asks for 2e+13 ")


# -- empty lists, seed, workers --------------------------------------------------------------

def test_no_sonars_is_refused(refused, tmp_path):
    (tmp_path / "x.toml").write_text('name = "x"\nsonars = []\n')
    assert refused("run", "x.toml", "--out", "r") == (
        "fewbeam: error: x.toml: sonars = []: expected a non-empty list of presets (single, "
        "three, three-fan), sonar .toml files or tables")


def test_no_policies_is_refused(refused, tmp_path):
    (tmp_path / "x.toml").write_text('name = "x"\npolicies = []\n')
    assert refused("run", "x.toml", "--out", "r") == (
        "fewbeam: error: x.toml: policies = []: expected a non-empty list of auto, expected-loss, "
        "single-beam-reaction, oracle, never-avoid")


def test_a_negative_seed_is_refused_by_name_and_binds_nothing(refused, tiny, capsys):
    assert refused("run", str(tiny), "--seed", "-1", "--out", "r") == (
        "fewbeam run: error: argument --seed: -1 is not a whole number ≥ 0")
    assert main(["run", str(tiny), "--out", "r", "--workers", "1"]) == 0   # the next run works


def test_no_workers_is_refused(refused, tiny):
    assert refused("run", str(tiny), "--workers", "0", "--out", "r") == (
        "fewbeam run: error: argument --workers: 0 is not a whole number ≥ 1")


# -- missing directories ------------------------------------------------------------------

def test_export_of_a_missing_directory_creates_nothing(refused):
    assert refused("export", "nothere") == (
        "fewbeam: error: nothere: no such directory; `fewbeam reproduce --out nothere` or "
        "`fewbeam run FILE.toml --out nothere` makes one")


def test_report_of_a_missing_directory_creates_nothing(refused, tmp_path):
    assert refused("report", "nothere").startswith("fewbeam: error: nothere: no such directory")
    (tmp_path / "empty").mkdir()
    assert refused("report", "empty").startswith(
        "fewbeam: error: empty: holds no campaign (no campaign.sqlite)")


# -- file-system errors ----------------------------------------------------------------------

def test_out_naming_an_existing_file(refused, tiny, tmp_path):
    (tmp_path / "afile").write_text("")
    assert refused("run", str(tiny), "--out", "afile") == (
        "fewbeam: error: --out afile: is a file, not a directory")
    assert refused("demo", "--out", "afile") == (
        "fewbeam: error: --out afile: is a file, not a directory")


def test_out_below_a_file(refused, tiny, tmp_path):
    (tmp_path / "afile").write_text("")
    assert refused("run", str(tiny), "--out", "afile/sub") == (
        f"fewbeam: error: --out afile/sub: cannot be created: {tmp_path / 'afile'} is a file, "
        "not a directory")


def test_an_unwritable_out(refused, tiny, unwritable):
    err = refused("run", str(tiny), "--out", str(unwritable / "r"))
    assert err.startswith(f"fewbeam: error: --out {unwritable / 'r'}: cannot be created in "
                          f"{unwritable} (")


def test_environment_naming_a_directory(refused, tmp_path):
    assert refused("info", "--environment", str(tmp_path)) == (
        f"fewbeam: error: --environment {tmp_path}: is a directory, not a TOML file")


def test_run_given_a_directory(refused, tmp_path):
    (tmp_path / "exp.toml").mkdir()
    assert refused("run", "exp.toml", "--out", "r") == (
        "fewbeam: error: exp.toml: is a directory, not a TOML file")
    (tmp_path / "experiments").mkdir()
    assert refused("run", "experiments", "--out", "r") == (
        "fewbeam: error: experiments: is a directory; an experiment is a TOML file or one of "
        "the built-in names (density, height, radius, surge, yaw)")


def test_an_unreachable_scheduler_fails_fast(refused, tiny):
    pytest.importorskip("dask.distributed")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    err = refused("run", str(tiny), "--scheduler", f"tcp://127.0.0.1:{port}", "--out", "r")
    assert err.startswith(f"fewbeam: error: --scheduler tcp://127.0.0.1:{port}: no Dask "
                          "scheduler answered within 5 s")


# -- messages in the user's units and names ---------------------------------------------------

def test_an_azimuth_in_degrees(refused, tmp_path):
    (tmp_path / "s.toml").write_text(SONAR + "[[beams]]\nazimuth_deg = 0.0\n"
                                              "[[beams]]\nazimuth_deg = 400\n")
    assert refused("info", "--sonar", "s.toml") == (
        "fewbeam: error: s.toml: beams[1].azimuth_deg = 400° is outside the allowed range "
        "[-180, 180]°")


def test_a_surge_in_knots(refused, tmp_path):
    (tmp_path / "x.toml").write_text('name = "x"\nruns = 2\n[vehicle]\nsurge_kn = 50\n')
    assert refused("run", "x.toml", "--out", "r") == (
        "fewbeam: error: x.toml: vehicle.surge_kn = 50 kn is outside the allowed range "
        "(0, 38.8769] kn")


def test_a_sonar_without_beams(refused, tmp_path):
    (tmp_path / "s.toml").write_text(SONAR)
    assert refused("info", "--sonar", "s.toml") == (
        "fewbeam: error: s.toml: missing key 'beams' (at least one [[beams]] table)")


def test_a_beam_too_wide_to_detect_anything_is_described_not_nan(tmp_path, capsys):
    wide = "".join(f"[[beams]]\nname = \"{n}\"\nazimuth_deg = {a}\nhorizontal_width_deg = {w}\n"
                   f"vertical_width_deg = {v}\n" for n, a, w, v in (
                       ("port", 15, 179, 20), ("centre", 0, 10, 10), ("starboard", -15, 179, 20)))
    (tmp_path / "s.toml").write_text(SONAR + wide)
    assert main(["info", "--sonar", str(tmp_path / "s.toml")]) == 0
    out = capsys.readouterr().out
    assert "nan" not in out.lower()
    assert ("cut-off      port: none: a -30 dB obstacle at 50 m stays below this beam's "
            "detection threshold even on its axis") in out
    assert "cut-off    centre: [-8.79°, +8.79°]" in out


# -- outputs ---------------------------------------------------------------------------------

def test_plot_prints_the_file_it_wrote(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "figs").mkdir()
    for out, written in (("figs", "figs/beam-pattern-single.png"), ("noext", "noext.png"),
                         ("fig.v2", "fig.v2.png"), ("b.svg", "b.svg")):
        assert main(["plot", "beam-pattern", "--sonar", "single", "--out", out]) == 0
        assert capsys.readouterr().out == f"wrote {written}\n"
        assert (tmp_path / written).stat().st_size > 1000


@pytest.fixture()
def campaign(tmp_path_factory):
    root = tmp_path_factory.mktemp("campaign")
    (root / "tiny.toml").write_text(TINY)
    assert main(["run", str(root / "tiny.toml"), "--out", str(root / "r"), "--workers", "1"]) == 0
    return root / "r"


def test_export_to_a_file_and_to_standard_output(campaign, tmp_path, capsys):
    capsys.readouterr()
    assert main(["export", str(campaign), "--output", str(tmp_path / "e.csv")]) == 0
    written = (tmp_path / "e.csv").read_text()
    assert capsys.readouterr().err == f"wrote {tmp_path / 'e.csv'}\n"
    assert main(["export", str(campaign), "--output", "-"]) == 0
    assert capsys.readouterr().out == written
    header, first, *_ = written.splitlines()
    assert header.endswith(",first_detection_range_m")
    detections = json.loads(first[first.index('"['):].strip('"'))
    assert len(detections) == 3 and all(d is None or isinstance(d, float) for d in detections)
    assert "None" not in written
    assert main(["export", str(campaign)]) == 0
    assert (campaign / "episodes.csv").read_text() == written


def test_export_to_a_pipe_closed_early_is_quiet(tmp_path):
    """More rows than a pipe holds, read by `head -1`: no 'Broken pipe' error."""
    import os
    import subprocess
    import sys

    from fewbeam.campaign.experiments import load_experiment
    from fewbeam.campaign.runner import campaign_config
    from fewbeam.campaign.store import Store

    experiment = load_experiment({"name": "big", "runs": 5000, "sonars": ["single"],
                                  "policies": ["auto"]})
    with Store(tmp_path) as store:
        store.bind(campaign_config([experiment], None), version="test", seed=0)
        store.insert([("big", 0, "base", m, "single", "auto", "goal", 40.0, 100.0, 2.0, 1, 80,
                       "[None, 41.25, 12.5]") for m in range(5000)])
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    done = subprocess.run(
        ["bash", "-c", f"{sys.executable} -m fewbeam export {tmp_path} --output - | head -1"],
        capture_output=True, text=True, env=env)
    assert done.stdout.startswith("experiment,setting,")
    assert done.stderr == ""


def test_export_refuses_an_output_it_cannot_write(campaign, refused, tmp_path):
    assert refused("export", str(campaign), "--output", str(tmp_path)) == (
        f"fewbeam: error: --output {tmp_path}: is a directory; name a file (or - for standard "
        "output)")
    assert refused("export", str(campaign), "--output", "no/such.csv") == (
        "fewbeam: error: --output no/such.csv: no such directory no")


def test_help_names_every_preset_and_the_demos_vehicles(capsys):
    parser = build_parser()
    for command in ("demo", "info"):
        with pytest.raises(SystemExit):
            parser.parse_args([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "never-avoid, the single-beam sonar, the two three-beam layouts" in text
    assert "three-fan" in text and "oracle" in text
    assert "preset name (single, three, three-fan) or a sonar TOML file" in text
