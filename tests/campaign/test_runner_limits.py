"""What a campaign refuses before it starts, how it shows progress, and its workers' lifetime."""

from __future__ import annotations

import io
import itertools
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fewbeam._config import ConfigError
from fewbeam.campaign.experiments import load_experiment
from fewbeam.campaign.runner import EpisodeProgress, _batches, run_campaign
from fewbeam.campaign.store import Store

ONE_SETTING = """
name = "one"
runs = 2
sonars = ["single"]
policies = ["auto", "never-avoid"]
[world]
n_obstacles = 3
"""


@pytest.fixture()
def one(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text(ONE_SETTING)
    return load_experiment(str(path))


def test_batches_are_generated_lazily_so_memory_does_not_grow_with_runs(one, tmp_path):
    with Store(tmp_path / "s") as store:
        batches = _batches([one], store, 10 ** 12, 2, 0, None)
        first = list(itertools.islice(batches, 3))
    size = 25                                   # the largest batch, for a huge campaign
    assert [b[2] for b in first] == [tuple(range(k * size, (k + 1) * size)) for k in range(3)]


def test_a_campaign_that_cannot_fit_in_the_store_is_refused_before_anything_exists(one,
                                                                                   tmp_path):
    out = tmp_path / "huge"
    with pytest.raises(ConfigError) as info:
        run_campaign([one], out, runs=100_000_000_000, runs_option="--runs", progress=False)
    message = str(info.value)
    assert message.startswith("--runs 100000000000 asks for 2e+11 episodes (one: 1 setting(s) "
                              "× 100000000000 maps × 2 vehicles)")
    assert "SQLite's limit of" in message and message.endswith("Ask for fewer runs.")
    assert not out.exists()


def test_a_huge_runs_in_the_file_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text(ONE_SETTING.replace("runs = 2", "runs = 10000000000000"))
    out = tmp_path / "big"
    with pytest.raises(ConfigError, match=rf"^{path}: runs = 10000000000000 asks for 2e\+13 "):
        run_campaign([load_experiment(str(path))], out, progress=False)
    assert not out.exists()


@pytest.mark.parametrize("kwargs, message", [
    ({"seed": -1}, "seed = -1: expected a whole number ≥ 0"),
    ({"workers": 0}, "workers = 0: expected a whole number ≥ 1"),
    ({"runs": 0}, "runs = 0: expected a whole number ≥ 1"),
    ({"runs": -3}, "runs = -3: expected a whole number ≥ 1"),
])
def test_bad_numbers_are_refused_and_leave_nothing_bound(one, tmp_path, kwargs, message):
    out = tmp_path / "c"
    with pytest.raises(ConfigError, match=message):
        run_campaign([one], out, progress=False, **kwargs)
    assert not out.exists()


def test_an_unreachable_scheduler_fails_fast_and_leaves_nothing(one, tmp_path):
    pytest.importorskip("dask.distributed")
    with socket.socket() as s:              # a port where, once closed, nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "d"
    with pytest.raises(ConfigError, match=rf"^--scheduler tcp://127.0.0.1:{port}: no Dask "
                                          r"scheduler answered within 1 s"):
        run_campaign([one], out, scheduler=f"tcp://127.0.0.1:{port}", scheduler_timeout_s=1.0,
                     progress=False)
    assert not out.exists()


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_progress_lines_appear_at_the_interval_when_not_on_a_terminal():
    clock, stream = _Clock(), io.StringIO()
    bar = EpisodeProgress(1000, 200, mode="lines", every_s=10.0, stream=stream, clock=clock)
    clock.now = 4.0
    bar.update(40)                               # before the interval: no line
    clock.now = 10.0
    bar.update(60)
    clock.now = 25.0
    bar.update(100)                              # 15 s after the last line
    bar.close()
    assert stream.getvalue().splitlines() == [
        "fewbeam: 800 episodes to run (200 of 1000 already stored); a line every 10 s",
        "fewbeam: 300/1000 episodes (30 %), 10 episodes/s, about 1 min 10 s left",
        "fewbeam: 400/1000 episodes (40 %), 8 episodes/s, about 1 min 15 s left",
        "fewbeam: 400/1000 episodes; ran 200 in 25 s",       # (stopped early: what ran)
    ]


def test_progress_past_an_estimated_total_raises_the_total():
    """A design search's total is an estimate; more episodes than it must not read as 105 %
    or as a negative time left, and the last line counts what ran."""
    clock, stream = _Clock(), io.StringIO()
    bar = EpisodeProgress(100, 0, mode="lines", every_s=10.0, stream=stream, clock=clock)
    clock.now = 10.0
    bar.update(105)
    clock.now = 21.0
    bar.update(15)
    bar.close()
    assert stream.getvalue().splitlines() == [
        "fewbeam: 100 episodes to run; a line every 10 s",
        "fewbeam: 105/105 episodes (100 %), 10.5 episodes/s, about < 1 s left",
        "fewbeam: 120/120 episodes (100 %), 5.71 episodes/s, about < 1 s left",
        "fewbeam: 120/120 episodes; ran 120 in 21 s",
    ]


def test_a_campaign_prints_progress_lines_on_a_pipe(one, tmp_path, capsys):
    run_campaign([one], tmp_path / "p", progress_every_s=0.0)    # stderr is not a terminal
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "fewbeam: 4 episodes to run; a line every 0 s"
    assert err[1].startswith("fewbeam: 2/4 episodes (50 %), ")
    assert err[-1].startswith("fewbeam: 4/4 episodes; ran 4 in ")


LONG = """  # long enough that the tests always stop it before it ends
name = "long"
runs = 200000
sonars = ["single"]
policies = ["auto"]
"""


def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()      # fields from the state on


def _children(parent: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            fields = _stat(int(entry.name))
            if fields and int(fields[1]) == parent:
                try:
                    cmdline = (entry / "cmdline").read_bytes()
                except OSError:
                    continue
                if b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
                    out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    fields = _stat(pid)
    return fields is not None and fields[0] not in ("Z", "X")


def _cpu_s(pid: int) -> float:
    fields = _stat(pid)
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK") if fields else 0.0


def _start_working_campaign(tmp_path) -> tuple[subprocess.Popen, list[int]]:
    """`fewbeam run` with 2 workers in its own session, once both workers have ≥ 1 s of CPU."""
    path = tmp_path / "long.toml"
    path.write_text(LONG)
    cmd = [sys.executable, "-m", "fewbeam", "run", str(path), "--workers", "2",
           "--out", str(tmp_path / "out")]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2] / "src")}
    # SIGINT as a shell's foreground job gets it: a job started in the background (nohup, &)
    # inherits SIGINT ignored, and Python then never turns it into KeyboardInterrupt
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    workers: list[int] = []
    while time.monotonic() < deadline and proc.poll() is None:
        workers = _children(proc.pid)
        if len(workers) == 2 and all(_cpu_s(w) >= 1.0 for w in workers):
            break
        time.sleep(0.1)
    assert proc.poll() is None and len(workers) == 2, "the workers never got to work"
    return proc, workers


def _gone(workers: list[int], within_s: float = 15.0) -> bool:
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    return not any(_alive(w) for w in workers)


def _cleanup(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)       # whatever is left of the group
    except ProcessLookupError:
        pass
    proc.wait()
    proc.stderr.close()


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="lists processes with /proc")


@needs_proc
def test_workers_exit_when_the_campaign_driver_is_killed(tmp_path):
    proc, workers = _start_working_campaign(tmp_path)
    try:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert _gone(workers)
    finally:
        _cleanup(proc)


@needs_proc
def test_an_interrupt_to_the_driver_alone_ends_the_campaign_and_its_workers(tmp_path):
    """As `timeout -s INT` or `kill -INT` do (a terminal's Ctrl-C reaches the workers too)."""
    proc, workers = _start_working_campaign(tmp_path)
    try:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130
        assert err.decode().splitlines()[-1] == (
            "fewbeam: interrupted; the same command resumes a campaign")
        assert _gone(workers)
    finally:
        _cleanup(proc)
