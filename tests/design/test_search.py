"""The design search: the same trials and front whatever the workers and wherever it was
stopped, invalid layouts stored with their reason, a directory of another search refused."""

from __future__ import annotations

import optuna
import pytest

from fewbeam._config import ConfigError
from fewbeam.design import search as search_module
from fewbeam.design.search import (
    DesignStore,
    evaluate_layout,
    load_study,
    pareto_front,
    run_search,
)
from fewbeam.design.spec import layout_key, load_design
from fewbeam.sonar import load_sonar

SPEC = {"name": "tiny-design", "maps": 3, "candidates": 6, "population": 3,
        "fresh_maps": 3, "compare": ["single", "three"],
        "space": {"beams": [1, 2], "azimuth_deg": [5.0, 20.0], "azimuth_step_deg": 5.0,
                  "horizontal_width_deg": [8.0, 12.0], "vertical_width_deg": 10.0,
                  "width_step_deg": 2.0},
        "world": {"n_obstacles": 6}}


def trials(directory):
    return [(t.number, t.state.name, t.values, sorted(t.params.items()))
            for t in load_study(directory).get_trials()]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("design") / "a"
    result = run_search(load_design(SPEC), out, workers=1, progress=False)
    return out, result


def test_a_search_evaluates_whole_generations_of_distinct_layouts(uninterrupted):
    out, result = uninterrupted
    listed = trials(out)
    assert len(listed) % 3 == 0 and result.trials == len(listed)
    complete = {layout_key(load_sonar(load_design(SPEC).layout(dict(p))))
                for _, state, _, p in listed if state == "COMPLETE"}
    assert len(complete) >= 6
    store = DesignStore(out)
    try:
        for key in complete:
            e = store.evaluation(key)
            assert e.maps == 3 and 0 <= e.failures <= 3
        for _, state, values, p in listed:
            if state == "COMPLETE":
                e = store.evaluation(layout_key(load_sonar(load_design(SPEC).layout(dict(p)))))
                assert values[0] == pytest.approx(e.failures_per_1000)
                assert values[1] == dict(p).get("beams", 1)
    finally:
        store.close()
    # the front is the non-dominated set of the evaluated layouts
    costs = [p[2] for p in result.front]
    assert costs == sorted(costs)
    fails = [p[3].failures for p in result.front]
    assert fails == sorted(fails, reverse=True) and len(set(fails)) == len(fails)
    assert set(result.baselines) == {"single", "three"}


def test_two_workers_give_the_same_trials(uninterrupted, tmp_path):
    out, _ = uninterrupted
    run_search(load_design(SPEC), tmp_path / "b", workers=2, progress=False)
    assert trials(tmp_path / "b") == trials(out)


@pytest.mark.parametrize("where", ["evaluating", "asking"])
def test_a_search_stopped_anywhere_resumes_to_the_same_trials(uninterrupted, tmp_path,
                                                              monkeypatch, where):
    out, _ = uninterrupted
    calls = {"n": 0}
    if where == "evaluating":             # mid-generation: some candidates stored, none told
        real = search_module.evaluate_layout

        def dying(*args):
            calls["n"] += 1
            if calls["n"] == 4:               # the 2 compared sonars, then 1 of generation 0
                raise KeyboardInterrupt
            return real(*args)

        monkeypatch.setattr(search_module, "evaluate_layout", dying)
    else:                                 # a generation half asked
        real_ask = optuna.study.Study.ask

        def dying_ask(self, *args, **kwargs):
            calls["n"] += 1
            if calls["n"] == 5:               # generation 1's second trial
                raise KeyboardInterrupt
            return real_ask(self, *args, **kwargs)

        monkeypatch.setattr(optuna.study.Study, "ask", dying_ask)
    with pytest.raises(KeyboardInterrupt):
        run_search(load_design(SPEC), tmp_path / "c", workers=1, progress=False)
    assert any(state == "RUNNING" for _, state, _, _ in trials(tmp_path / "c"))
    monkeypatch.undo()
    run_search(load_design(SPEC), tmp_path / "c", workers=1, progress=False)
    assert trials(tmp_path / "c") == trials(out)


def test_a_directory_of_another_search_is_refused(uninterrupted):
    out, _ = uninterrupted
    with pytest.raises(ConfigError, match="another seed"):
        run_search(load_design(SPEC), out, seed=1, progress=False)
    with pytest.raises(ConfigError, match="another spec"):
        run_search(load_design({**SPEC, "maps": 4}), out, progress=False)


def test_a_layout_whose_models_cannot_be_built_is_stored_with_its_reason():
    spec = load_design(SPEC)
    table = spec.layout({"beams": 2, "pair1_azimuth_deg": 5.0})
    table["beams"][0]["azimuth_deg"] = table["beams"][1]["azimuth_deg"] = 0.0   # the same axis
    [(key, _, reason, rows)] = evaluate_layout(spec.scenario, spec.name, table, 2, 0)
    assert reason and rows == []
    assert key == layout_key(load_sonar(table))


def test_pareto_front_keeps_the_first_of_equal_points():
    E = search_module.Evaluation
    points = [("x", {}, 2.0, E("x", 10, 1, 0, 0)), ("y", {}, 2.0, E("y", 10, 1, 0, 0)),
              ("z", {}, 1.0, E("z", 10, 3, 1, 0))]
    assert [p[0] for p in pareto_front(points)] == ["z", "x"]


def test_a_dask_local_cluster_gives_the_same_trials(uninterrupted, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    out, _ = uninterrupted
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        run_search(load_design(SPEC), tmp_path / "d", scheduler=cluster, progress=False)
    assert trials(tmp_path / "d") == trials(out)
