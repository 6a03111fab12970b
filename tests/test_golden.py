"""Stored episodes (``data/golden_episodes.json``) come out exactly as they were stored.

The file was written by ``data/make_golden_episodes.py`` before the per-ping
logic was rewritten as one compiled loop; every field must match to the bit,
but the recorded beliefs and pings, which float32 kernels compiled for the host
processor round differently on another processor (to a relative 1e-6).
"""

from __future__ import annotations

import importlib.util
import json
from functools import cache
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
_spec = importlib.util.spec_from_file_location("make_golden_episodes",
                                               DATA / "make_golden_episodes.py")
golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(golden)

GOLDEN = json.loads((DATA / "golden_episodes.json").read_text())


@cache
def _scenario(case: str):
    spec = GOLDEN["cases"][case]
    return golden.scenario(spec["sonar"], spec["spec"])


@pytest.mark.parametrize("stored", GOLDEN["episodes"],
                         ids=[f"{e['case']}-{e['policy']}-{e['map_seed']}"
                              for e in GOLDEN["episodes"]])
def test_episode_is_reproduced_exactly(stored):
    sc = _scenario(stored["case"])
    result = golden.episode(sc, stored["policy"], stored["map_seed"])
    expected = {k: v for k, v in stored.items() if k not in ("case", "policy", "map_seed",
                                                              "history")}
    assert golden.as_record(result) == expected
    if "history" in stored:
        recorded = golden.episode(sc, stored["policy"], stored["map_seed"], record=True)
        assert golden.as_record(recorded) == expected
        history = golden.history_digest(recorded.history)
        for key in ("belief", "ping"):          # float32 kernels: to a relative 1e-6
            assert history.pop(key) == pytest.approx(stored["history"][key],
                                                     rel=golden.SUMMARY_RTOL), key
        assert history == {k: v for k, v in stored["history"].items()
                           if k not in ("belief", "ping")}
