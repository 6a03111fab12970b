"""The campaign report: ``DIR/report.md`` and its figures, every number from the database.

Per experiment, one table: a block of rows per setting, a row per vehicle,
with how its runs ended — collisions and failures (a collision or leaving the
area, :data:`~fewbeam.campaign.store.FAILURES`) with Clopper–Pearson 95 %
intervals, departures from the area, timeouts — and its mean detour over
the runs that reached the goal.  Every sonar vehicle but the first is
compared with the first (the first sonar of the experiment file with its
first sonar-dependent policy: ``single (auto)`` in the paper's experiments),
on collisions and on failures: McNemar's exact test of the paired outcomes
and the paired rate ratio with Tang's score interval.  The density
experiment gets the paper's fig10 (collisions per 1000 runs vs number of
obstacles, with intervals) and a sample run (fig6) on the first map of its
10-obstacle setting where the first sonar vehicle and another ended
differently; the radius experiment's table stands beside the paper's
published counts.

The counts come from SQL aggregates, so writing the report takes memory
independent of the number of episodes.
"""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .._config import ConfigError  # noqa: E402
from .experiments import BASELINES, DEFAULT_POLICIES, build_settings  # noqa: E402
from .stats import clopper_pearson, mcnemar_counts, paired_rate_ratio_counts  # noqa: E402
from .store import DB_NAME, FAILURES, OutcomeCounts, Store  # noqa: E402

PAPER_RADIUS_TABLE = {0.5: (0, 0), 1.0: (3, 0), 2.0: (19, 2), 3.0: (28, 5), 4.0: (39, 12)}
"""The paper's tab:tab5: collisions per 1000 runs, (single beam, three beams), by radius (m)."""

SAMPLE_OBSTACLES = 10
"""The sample run (fig6) is drawn on a map of the density setting with this many obstacles
(the paper's default scenario); the first setting when there is none."""

def _label(sonar: str, policy: str) -> str:
    return policy if sonar == "-" else f"{sonar} ({policy})"


def combo_order(resolved: dict) -> list[tuple[str, str]]:
    """(sonar, policy) in the experiment file's order, from a stored experiment description.

    Policies in the order listed, each sonar-dependent policy with every sonar
    in the order listed (the runner's order).  The sonars are stored as their
    ``repr``; the sonar's own name is the ``name=`` that follows its beams.

    >>> combo_order({"source": {"policies": ["auto", "oracle"]},
    ...              "sonars": ["Sonar(beams=(Beam(name='c'),), name='three', frequency_hz=1)",
    ...                         "Sonar(beams=(Beam(name='c'),), name='single', frequency_hz=1)"]})
    [('three', 'auto'), ('single', 'auto'), ('-', 'oracle')]
    """
    names = []
    for text in resolved.get("sonars", []):
        match = re.search(r"\), name=('(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\"), frequency_hz=",
                          text)
        if match:
            names.append(ast.literal_eval(match.group(1)))
    order = []
    for policy in resolved.get("source", {}).get("policies", DEFAULT_POLICIES):
        order.extend([("-", policy)] if policy in BASELINES else [(n, policy) for n in names])
    return order


NOTES = """How to read the tables. Every map of a setting is run once by every vehicle, with \
the same obstacles and noise (a paired design). A run ends at the goal (the far edge of the \
area), in a **collision**, by **leaving the area** (sideways or backward), or at the time \
limit (**timeout**: still travelling).

* **Failure** = a collision or leaving the area: a vehicle that leaves the area has not \
reached its goal. A timeout is counted apart, as neither a failure nor a success. \
Collisions are also shown, and tested, on their own.
* Counts are out of the setting's maps (the paired runs), with Clopper–Pearson 95 % \
intervals in brackets, in runs.
* **Mean detour** (m): path length minus the straight distance from the start to the goal \
line (the area's length), averaged over the runs that reached the goal ("–" when none did). \
An episode ends at the first ping past the line, so a straight run reads a little above 0 \
(at most one ping's travel: 1.3 m at 5 kn and 2 pings a second); never-avoid's runs to the \
goal are straight (but for navigation error) and show that offset.
* **vs R** (R is named in the columns' header): every other sonar vehicle against R, the \
experiment's first sonar vehicle (the first of its file's `sonars` with its first \
sonar-dependent policy: single (auto) in the paper's experiments), on the same maps. *p* is \
McNemar's exact test of the paired outcomes (in parentheses: maps where only this vehicle \
collided, or failed, vs maps where only R did); the ratio is this vehicle's rate over R's, \
with Tang's score 95 % interval for paired proportions (below 1: fewer than R). Each *p* is \
one comparison's, not corrected for the number of comparisons in the report."""


def write_report(directory: str | Path) -> Path:
    """Write ``report.md`` (and PNG figures) for the campaign stored in ``directory``.

    ``directory`` must hold a campaign (nothing is created otherwise).
    """
    directory = Path(directory)
    with Store(directory, create=False) as store:
        config, version, seed = store.stored_config()
        settings = store.settings()
        counts = store.outcome_counts()
        episodes = sum(c.episodes for c in counts.values())
        experiments: dict[str, dict] = {}
        for name, index, label, maps in settings:
            experiments.setdefault(name, {})[index] = {"label": label, "maps": maps}
        body = []
        for name, by_setting in experiments.items():
            resolved = config.get("experiments", {}).get(name, {})
            present = {(s, p) for (e, _, s, p) in counts if e == name}
            order = combo_order(resolved)
            combos = ([c for c in order if c in present]
                      + sorted(present - set(order), key=lambda c: (c[0] == "-", c)))
            sonar_combos = [c for c in combos if c[0] != "-"]
            reference = sonar_combos[0] if sonar_combos else None
            others = sonar_combos[1:]
            body += _experiment_table(store, name, resolved, by_setting, combos, reference,
                                      others, counts)
            if name == "density":
                figure = _density_figure(name, by_setting, combos, counts,
                                         directory / "fig10-density.png")
                body += [f"![collisions per 1000 runs vs number of obstacles]({figure.name})",
                         "", "Collisions per 1000 runs with Clopper–Pearson 95 % intervals "
                         "(the markers of each vehicle are shifted sideways so that their "
                         "intervals do not overlap).", ""]
            if name == "radius" and sonar_combos:
                body += _radius_table(name, by_setting, sonar_combos, counts)
            if name == "density" and resolved and others:
                body += _sample_run(store, name, resolved["source"], by_setting, combos,
                                    reference, others, seed, directory)
        lines = ["# fewbeam campaign report", "",
                 f"fewbeam {version}, campaign seed {seed}, {episodes} episodes "
                 f"(`{directory / DB_NAME}`).", "", NOTES, "", *body]
    path = directory / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _experiment_table(store, name, resolved, by_setting, combos, reference, others,
                      counts) -> list[str]:
    """The experiment's table: per setting, a row per vehicle (see the module docstring)."""
    lengths = _goal_distances(resolved)
    collided = {c: store.paired_counts(name, reference, c) for c in others}
    failed = {c: store.paired_counts(name, reference, c, events=FAILURES) for c in others}
    lines = [f"## {name}", ""]
    header = ["setting", "vehicle", "collisions [95 % CI]", "left the area", "timeout",
              "failures [95 % CI]", "mean detour (m)"]
    if others:
        ref = _label(*reference)
        lines += [f"Compared with {ref}: " + ", ".join(_label(*c) for c in others) + ".", ""]
        header += [f"collisions vs {ref}: p; ratio [95 % CI]",
                   f"failures vs {ref}: p; ratio [95 % CI]"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for index in sorted(by_setting):
        s = by_setting[index]
        for k, combo in enumerate(combos):
            c = counts.get((name, index, *combo))
            cells = [f"{s['label']} ({s['maps']} maps)" if k == 0 else "", _label(*combo)]
            if c is None:
                cells += ["–"] * (len(header) - 2)
            else:
                length = lengths.get(index, math.nan)
                detour = c.goal_path_m - length
                cells += [_count_text(c.collision, c.episodes), str(c.left_area),
                          str(c.timeout), _count_text(c.failures, c.episodes),
                          "–" if math.isnan(detour) else f"{detour:.1f}"]
                if others:
                    if combo == reference:
                        cells += ["(reference)", "(reference)"]
                    elif combo in others:
                        cells += [_comparison_text(collided[combo].get(index), "collisions"),
                                  _comparison_text(failed[combo].get(index), "failures")]
                    else:
                        cells += ["–", "–"]
            lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def _goal_distances(resolved: dict) -> dict[int, float]:
    """{setting: straight distance from the start to the goal line, m} of a stored experiment
    (empty if its settings cannot be rebuilt here)."""
    try:
        settings = build_settings(resolved.get("source", {}), where=resolved.get("name", ""))
    except ConfigError:
        return {}
    return {s.index: s.world.length_m - s.world.start.x_m for s in settings}


def _count_text(k: int, n: int) -> str:
    lo, hi = clopper_pearson(k, n)
    return f"{k} [{lo * n:.1f}, {hi * n:.1f}]"


def _comparison_text(table, events: str) -> str:
    """McNemar's p (discordant maps) and the paired rate ratio of one paired 2×2 table: the
    compared vehicle is the table's second, the reference its first."""
    if table is None:
        return "–"
    both, only_reference, only_this, neither = table
    test = mcnemar_counts(only_this, only_reference)
    ratio = paired_rate_ratio_counts(both, only_this, only_reference, neither)
    return (f"{test.p_value:.2g} ({test.only_first} vs {test.only_second}); "
            + _ratio_text(ratio, events))


def _ratio_text(r, events: str = "collisions") -> str:
    if math.isnan(r.ratio):
        return f"– (no {events})"

    def fmt(v):
        return "∞" if math.isinf(v) else f"{v:.2g}"

    return f"{fmt(r.ratio)} [{fmt(r.low)}, {fmt(r.high)}]"


def _value(label: str) -> float:
    return float(label.split("=")[-1])


def _density_figure(name, by_setting, combos, counts, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.8, 4.4))
    order = sorted(by_setting, key=lambda i: _value(by_setting[i]["label"]))
    x = [_value(by_setting[i]["label"]) for i in order]
    spacing = min((b - a for a, b in zip(x, x[1:], strict=False)), default=1.0)
    shift = 0.12 * spacing
    for k, combo in enumerate(combos):
        xs, ys, lows, highs = [], [], [], []
        for xi, i in zip(x, order, strict=True):
            c = counts.get((name, i, *combo))
            if c is None:
                continue
            lo, hi = clopper_pearson(c.collision, c.episodes)
            rate = 1000.0 * c.collision / c.episodes
            xs.append(xi + (k - (len(combos) - 1) / 2.0) * shift)
            ys.append(rate)
            lows.append(rate - 1000.0 * lo)
            highs.append(1000.0 * hi - rate)
        ax.errorbar(xs, ys, yerr=[lows, highs], marker="os^vdP"[k % 6], ms=4, capsize=2.5,
                    lw=1.2, elinewidth=1.0, ls=("-", "--", ":", "-.")[k % 4],
                    label=_label(*combo))
    ax.set_xlabel("number of obstacles (radius 2 m)")
    ax.set_ylabel("collisions per 1000 runs")
    ax.set_title("collisions vs obstacle density (paper fig10); bars: Clopper–Pearson 95 %",
                 fontsize=9)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _radius_table(name, by_setting, sonar_combos, counts: dict[tuple, OutcomeCounts]
                  ) -> list[str]:
    ours = [f"ours {_label(*c)}" for c in sonar_combos]
    header = ["radius (m)", "paper single", "paper three", *ours]
    lines = ["Beside the paper's tab:tab5 (collisions per 1000 runs; ours scaled to 1000 when "
             "fewer maps were run; the paper gives no vertical widths, so its three-beam "
             "sonar may be either layout):", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for i in sorted(by_setting, key=lambda i: _value(by_setting[i]["label"])):
        radius = _value(by_setting[i]["label"])
        cells = [f"{radius:g}", *map(str, PAPER_RADIUS_TABLE.get(radius, ("–", "–")))]
        for combo in sonar_combos:
            c = counts.get((name, i, *combo))
            cells.append(f"{1000 * c.collision / c.episodes:.0f}" if c else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


class SampleMap(NamedTuple):
    """The map of the sample run (fig6) and why it was chosen."""

    map_id: int
    differ: bool
    """Whether the sonars' outcomes differ on it (else it is map 0, the fallback)."""
    why: str


def choose_sample_map(store: Store, experiment: str, setting: int, reference: tuple[str, str],
                      others: list[tuple[str, str]]) -> SampleMap | None:
    """The map of fig6: the first of a setting on which ``reference`` and one of ``others``
    (each a (sonar, policy)) ended differently, from the stored episodes.

    When they ended alike on every stored map: map 0, saying so; None when
    map 0 is not stored either.
    """
    map_id = store.first_differing_map(experiment, setting, reference, others)
    if map_id is not None:
        outcomes = store.outcomes(experiment, setting, range(map_id, map_id + 1))[map_id]
        differ = [c for c in others if outcomes.get(c, outcomes[reference])
                  != outcomes[reference]]
        return SampleMap(map_id, True,
                         f"the first on which {_label(*reference)} ended differently from "
                         + " and ".join(_label(*c) for c in differ))
    if not store.outcomes(experiment, setting, range(0, 1)).get(0):
        return None
    return SampleMap(0, False,
                     f"map 0, since on no stored map did {_label(*reference)} end "
                     "differently from " + " or ".join(_label(*c) for c in others))


def _sample_run(store, name, source, by_setting, combos, reference, others, seed,
                directory) -> list[str]:
    """Re-run one illustrative map of the density experiment with every vehicle (fig6).

    The setting is the one with :data:`SAMPLE_OBSTACLES` obstacles (else the
    first); the map is chosen from the stored outcomes
    (:func:`choose_sample_map`); the episodes are re-run from their stored
    seeds, which gives the stored episodes (tested), and the caption says if
    an outcome differs from the stored one.
    """
    import numpy as np

    from .. import plots
    from ..episode import run_episode
    from .experiments import load_experiment
    from .runner import scenario_for, streams

    try:
        experiment = load_experiment(source)
    except ConfigError as err:
        return [f"(No sample run: the experiment cannot be rebuilt here: {err}.)", ""]
    stored = [s for s in experiment.settings if s.index in by_setting]
    chosen = next((s for s in stored if s.world.n_obstacles == SAMPLE_OBSTACLES),
                  stored[0] if stored else None)
    if chosen is None:
        return []
    picked = choose_sample_map(store, name, chosen.index, reference, others)
    if picked is None:
        return []
    map_id, differ, why = picked
    outcomes = store.outcomes(name, chosen.index, range(map_id, map_id + 1))[map_id]
    sonars = {s.name: s for s in experiment.sonars}
    first = experiment.sonars[0].name
    paths, ends, notes = {}, {}, []
    obstacles, world = None, chosen.world
    for sonar, policy in combos:
        sc = scenario_for(experiment, chosen.index, sonars[first if sonar == "-" else sonar])
        map_rng, sensor, motion = streams(seed, experiment.name, map_id)
        obstacles = sc.obstacles(map_rng)
        result = run_episode(sc, sc.policy(policy), obstacles, sensor, motion, record=True)
        label = _label(sonar, policy)
        start = np.array([[world.start.x_m, world.start.y_m]])
        paths[label] = np.vstack([start] + result.history["positions"])
        ends[label] = result.outcome
        was = outcomes.get((sonar, policy))
        notes.append(f"{label}: {result.outcome}, {result.interventions} interventions"
                     + (f" (stored: {was})" if was not in (None, result.outcome) else ""))
    n = world.n_obstacles
    figure = plots.sample_run(
        world, obstacles, paths, directory / "fig6-sample-run.png", outcomes=ends,
        title=f"density experiment, {n} obstacles, map {map_id}"
              + (": the first on which the sonars' outcomes differ" if differ
                 else ": no stored map on which the sonars' outcomes differ"))
    maps = by_setting[chosen.index]["maps"]
    kind = ("chosen because the sonars' outcomes differ on it, so not a typical map" if differ
            else "the sonars ended alike on every map")
    return [f"![sample run]({figure.name})", "",
            f"A sample run (fig6), {kind}: map {map_id} of the {maps} maps of the "
            f"{n}-obstacle setting, {why}. " + "; ".join(notes) + ".", ""]
