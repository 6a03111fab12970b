"""The design report: the front on fresh maps, ``DIR/report.md`` and its figures.

:func:`run_design` runs the search (:func:`~fewbeam.design.search.run_search`),
then the front's layouts beside the ``compare`` sonars on ``fresh_maps`` maps
the search never saw (a campaign in ``DIR/fresh``, resumable like any), and
writes the report from the two databases:

* the Pareto front (failures per 1000 on the search's maps against cost) as a
  figure, with every evaluated layout and the ``compare`` sonars;
* each re-evaluated front layout drawn like the paper's fig0 (its two-way
  beam patterns and cut-off angles);
* the fresh maps' campaign table: failures, collisions, departures, timeouts
  with Clopper–Pearson intervals, the mean detour, and McNemar's exact test of
  the paired failures against the reference layout and against one beam;
* a sentence on what each extra beam buys, and one on whether a layout of at
  most three beams beats the reference significantly on the fresh maps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..campaign.stats import (  # noqa: E402
    clopper_pearson,
    mcnemar_counts,
    paired_rate_ratio_counts,
)
from ..campaign.store import FAILURES, Store  # noqa: E402
from ..sonar import load_sonar  # noqa: E402
from .search import SearchResult, run_search  # noqa: E402
from .spec import DesignSpec  # noqa: E402

ALPHA = 0.05
"""The level at which a difference on the fresh maps is called significant."""


@dataclass(frozen=True)
class Pick:
    """A layout re-run on the fresh maps: from the front, or the best of its beam count."""

    name: str
    key: str
    table: dict
    cost: float
    search: object              # its Evaluation on the search's maps
    why: str                    # "front" or "best of N beams"

    @property
    def beams(self) -> int:
        return len(self.table["beams"])


def picks_for_fresh(result: SearchResult, front_max: int) -> list[Pick]:
    """The layouts the fresh maps re-run: the front (all, or ``front_max`` spread over cost),
    then, for every beam count the front lacks, the best layout of that count on the search's
    maps (fewest failures, then cost), so that what each extra beam buys can be read off."""
    front = list(result.front)
    if len(front) > front_max:
        idx = sorted({round(i * (len(front) - 1) / (front_max - 1)) for i in range(front_max)})
        front = [front[i] for i in idx]
    out = []
    for i, (key, table, cost, e) in enumerate(front):
        n = len(table["beams"])
        out.append(Pick(f"F{i + 1} ({n} beam{'s' if n > 1 else ''})", key, table, cost, e,
                        "front"))
    have = {p.beams for p in out}
    best: dict[int, tuple] = {}
    for key, table, cost, e in result.points:
        n = len(table["beams"])
        if n not in have and (n not in best or (e.failures, cost, key) < (
                best[n][3].failures, best[n][2], best[n][0])):
            best[n] = (key, table, cost, e)
    for n in sorted(best):
        key, table, cost, e = best[n]
        out.append(Pick(f"B{n} ({n} beam{'s' if n > 1 else ''})", key, table, cost, e,
                        f"best of {n} beams"))
    return out


def fresh_experiment(spec: DesignSpec, picks: list[Pick]) -> dict:
    """The fresh maps' campaign: the ``compare`` sonars, then the picks, each with ``auto``."""
    sonars = list(spec.compare_source) + [{**p.table, "name": p.name} for p in picks]
    return {"name": f"{spec.name}-fresh", "runs": spec.fresh_maps, "policies": ["auto"],
            "description": f"design {spec.name}: the front on fresh maps",
            "sonars": sonars, **spec.scenario}


def run_design(spec: DesignSpec, out, *, workers: int = 1, seed: int = 0, scheduler=None,
               progress: bool | None = None) -> Path:
    """Search, re-run the picks on fresh maps, write ``DIR/report.md``; returns its path."""
    from ..campaign.experiments import load_experiment
    from ..campaign.report import write_report
    from ..campaign.runner import run_campaign

    t0 = time.perf_counter()
    result = run_search(spec, out, workers=workers, seed=seed, scheduler=scheduler,
                        progress=progress)
    picks = picks_for_fresh(result, spec.front_max)
    experiment = load_experiment(fresh_experiment(spec, picks))
    fresh_dir = Path(out) / "fresh"
    run_campaign([experiment], fresh_dir, workers=workers, seed=seed, scheduler=scheduler,
                 progress=progress)
    write_report(fresh_dir)
    return write_design_report(spec, result, picks, Path(out), seed=seed,
                               elapsed_s=time.perf_counter() - t0)


def _rate(k: int, n: int) -> str:
    lo, hi = clopper_pearson(k, n)
    return f"{1000.0 * k / n:.1f} [{1000.0 * lo:.1f}, {1000.0 * hi:.1f}]"


def _describe(table: dict) -> str:
    sonar = load_sonar(table)
    beams = "; ".join(f"{math.degrees(b.azimuth_rad):+.0f} / "
                      f"{math.degrees(b.horizontal_width_rad):.0f} × "
                      f"{math.degrees(b.vertical_width_rad):.0f}" for b in sonar.beams)
    return f"{beams} ({sonar.beams[0].family}, {sonar.frequency_hz / 1e3:.0f} kHz)"


class Fresh:
    """The fresh maps' counts and paired tests, read from ``DIR/fresh``."""

    def __init__(self, out: Path, experiment: str):
        self.store = Store(out / "fresh", create=False)
        self.experiment = experiment
        self.counts = {sonar: c for (e, _, sonar, _), c in self.store.outcome_counts().items()
                       if e == experiment}

    def close(self) -> None:
        self.store.close()

    def test(self, name: str, reference: str):
        """(McNemar, rate ratio, this one's failures, the reference's) on the paired maps."""
        both, only_ref, only_this, neither = self.store.paired_counts(
            self.experiment, (reference, "auto"), (name, "auto"), events=FAILURES)[0]
        return (mcnemar_counts(only_this, only_ref),
                paired_rate_ratio_counts(both, only_this, only_ref, neither),
                self.counts[name].failures, self.counts[reference].failures)


def _test_text(t) -> str:
    test, ratio, _, _ = t
    r = "–" if math.isnan(ratio.ratio) else f"{ratio.ratio:.2g} [{ratio.low:.2g}, {ratio.high:.2g}]"
    return f"p = {test.p_value:.2g} ({test.only_first} vs {test.only_second}); {r}"


def write_design_report(spec: DesignSpec, result: SearchResult, picks: list[Pick], out: Path,
                        *, seed: int, elapsed_s: float) -> Path:
    """``DIR/report.md`` from the search's and the fresh campaign's databases."""
    experiment = f"{spec.name}-fresh"
    beams = {s.name: s.n_beams for s in spec.compare} | {p.name: p.beams for p in picks}
    fresh = Fresh(out, experiment)
    try:
        counts = fresh.counts
        single = "single" if "single" in counts else None
        straight = spec.setting.world.length_m - spec.setting.world.start.x_m
        rows = []
        for name in [s.name for s in spec.compare] + [p.name for p in picks]:
            c = counts[name]
            cells = [name, str(beams[name]), _rate(c.failures, c.episodes),
                     _rate(c.collision, c.episodes), str(c.left_area), str(c.timeout),
                     "–" if math.isnan(c.goal_path_m) else f"{c.goal_path_m - straight:.1f}"]
            for ref in (spec.reference, single):
                if ref is None:
                    cells.append("–")
                elif name == ref:
                    cells.append("(reference)")
                else:
                    cells.append(_test_text(fresh.test(name, ref)))
            rows.append(cells)
        steps = extra_beam_steps(picks, fresh)
        verdict = verdict_lines(picks, fresh, spec.reference)
        maps = next(iter(counts.values())).episodes
    finally:
        fresh.close()
    figure = pareto_figure(spec, result, picks, out / "pareto.png")
    drawings = layout_figures(spec, picks, out)
    lines = [f"# fewbeam design report: {spec.name}", "",
             *([spec.description, ""] if spec.description else []),
             f"Campaign seed {seed}. Search: {result.trials} trials (Optuna NSGA-II, population "
             f"{spec.population}), {result.evaluated} distinct layouts of which "
             f"{result.invalid} could not be built (no beam detects the design target at the "
             f"design range, or two beams' sectors cannot be told apart), each run on the same "
             f"{spec.maps} paired maps (`{spec.name}-search`). Objectives: failures per 1000 "
             f"maps (a collision or leaving the area) and cost ({_cost_text(spec)}). Fresh "
             f"maps: {maps} (`{experiment}`), which the search never saw. "
             f"{elapsed_s:.0f} s in all.", "",
             "## The front", "",
             f"![Pareto front]({figure.name})", "",
             "Every layout the search evaluated (grey), its Pareto front (line), and the "
             "compared sonars, on the search's maps. Those figures chose the front, so they are "
             "biased low; the fresh maps below are not. Below the front, the best layout of "
             "each beam count the front lacks (B*n*): the front stops where a layout already "
             "had no failure on the search's maps, which more beams cannot beat there.", "",
             "| layout | why | beams | cost | failures per 1000 (search maps) | beams: azimuth / "
             "horizontal × vertical width (deg) |", "|---|---|---|---|---|---|"]
    for p in picks:
        lines.append(f"| {p.name} | {p.why} | {p.beams} | {p.cost:.3g} | "
                     f"{p.search.failures_per_1000:.1f} | {_describe(p.table)} |")
    lines += [""]
    for name, path in drawings:
        lines += [f"![{name}]({path.name})", ""]
    header = ["sonar", "beams", "failures per 1000 [95 % CI]", "collisions per 1000 [95 % CI]",
              "left the area", "timeout", "mean detour (m)",
              f"failures vs {spec.reference}: p; ratio [95 % CI]",
              "failures vs single: p; ratio [95 % CI]"]
    lines += ["## On fresh maps", "",
              f"Each sonar's own policy (`auto`) on the same {maps} fresh maps. *p* is "
              "McNemar's exact test of the paired failures (in parentheses: maps where only "
              "this sonar failed vs only the reference), the ratio this sonar's failure rate "
              "over the reference's with Tang's score interval. Each *p* is one comparison's, "
              "not corrected for multiple comparisons. The full campaign report: "
              "[fresh/report.md](fresh/report.md).", "",
              "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lines += ["", "## What the extra beams buy", "", *steps, "", *verdict]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _cost_text(spec: DesignSpec) -> str:
    return ("the number of beams" if spec.cost == "beams"
            else "the transducers' total face area, cm²")


def _best_by_count(picks: list[Pick], counts: dict) -> dict[int, Pick]:
    """The re-run layout of each beam count with the fewest failures on the fresh maps."""
    best: dict[int, Pick] = {}
    for p in picks:
        c = counts[p.name]
        if p.beams not in best or c.failures < counts[best[p.beams].name].failures:
            best[p.beams] = p
    return best


def extra_beam_steps(picks: list[Pick], fresh: Fresh) -> list[str]:
    """A sentence per added beam: the best re-run layout of n beams against that of n − 1."""
    best = _best_by_count(picks, fresh.counts)
    out = []
    ns = sorted(best)
    for a, b in zip(ns, ns[1:], strict=False):
        pa, pb = best[a], best[b]
        ca, cb = fresh.counts[pa.name], fresh.counts[pb.name]
        test, ratio, _, _ = fresh.test(pb.name, pa.name)
        change = ("fewer" if cb.failures < ca.failures else
                  "more" if cb.failures > ca.failures else "as many")
        significant = "significant" if test.p_value < ALPHA else "not significant"
        out.append(f"* **{a} → {b} beams** ({pa.name} → {pb.name}): "
                   f"{1000 * ca.failures / ca.episodes:.1f} → "
                   f"{1000 * cb.failures / cb.episodes:.1f} failures per 1000 on the fresh maps, "
                   f"{change} ({significant}: McNemar p = {test.p_value:.2g}; "
                   f"{_maps(test.only_first)} where only the {b}-beam layout failed, "
                   f"{test.only_second} where only the {a}-beam one did).")
    if not out:
        out.append("* Only one beam count was re-run: nothing to compare.")
    return out


def _maps(n: int) -> str:
    return f"{n} map{'' if n == 1 else 's'}"


def verdict_lines(picks: list[Pick], fresh: Fresh, reference: str) -> list[str]:
    """Whether a re-run layout of at most three beams beats ``reference`` on the fresh maps."""
    better = []
    for p in picks:
        if p.beams <= 3:
            t = fresh.test(p.name, reference)
            if t[0].p_value < ALPHA and t[2] < t[3]:
                better.append((p, t))
    if better:
        return ["**Yes:** " + "; ".join(
            f"{p.name} ({_describe(p.table)}) fails less often than {reference} on the fresh "
            f"maps ({t[2]} vs {t[3]} failures, McNemar p = {t[0].p_value:.2g})"
            for p, t in better)
                + f": a layout of at most three beams beats {reference} significantly "
                  f"(p < {ALPHA})."]
    return [f"**No** re-run layout of at most three beams beats {reference} significantly on "
            f"the fresh maps (McNemar, p < {ALPHA})."]


def pareto_figure(spec: DesignSpec, result: SearchResult, picks: list[Pick],
                  path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.8, 4.4))
    ax.scatter([p[2] for p in result.points], [p[3].failures_per_1000 for p in result.points],
               s=10, color="0.7", label=f"evaluated layouts ({len(result.points)})")
    ax.step([p[2] for p in result.front], [p[3].failures_per_1000 for p in result.front],
            where="post", color="C0", lw=1.5)
    ax.scatter([p[2] for p in result.front], [p[3].failures_per_1000 for p in result.front],
               color="C0", zorder=3, label="Pareto front")
    for p in picks:
        ax.annotate(p.name.split()[0], (p.cost, p.search.failures_per_1000), fontsize=8,
                    textcoords="offset points", xytext=(4, 4), color="C0")
    for k, (name, (_, cost, e)) in enumerate(result.baselines.items()):
        ax.scatter([cost], [e.failures_per_1000], marker="s", color=f"C{k + 1}", zorder=4,
                   label=name)
    ax.set_xlabel(f"cost ({_cost_text(spec)})")
    ax.set_ylabel(f"failures per 1000 ({spec.maps} search maps)")
    ax.set_title(f"{spec.name}: layouts on the search's maps", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def layout_figures(spec: DesignSpec, picks: list[Pick], out: Path) -> list:
    """Each re-run layout's two-way patterns and cut-off angles (like fig0)."""
    from .. import plots
    from ..scenario import world_target_strength_db
    from ..sonar import simulator

    s = spec.setting
    ts = world_target_strength_db(s.world, s.estimate)
    drawn = []
    for p in picks:
        sonar = load_sonar({**p.table, "name": p.name})
        path = plots.beam_pattern(simulator(sonar, s.estimate),
                                  out / f"layout-{p.name.split()[0]}.png",
                                  target_strength_db=ts, design_range_m=s.world.design_range_m)
        drawn.append((p.name, path))
    return drawn


__all__ = ["ALPHA", "Fresh", "Pick", "extra_beam_steps", "fresh_experiment",
           "picks_for_fresh", "run_design", "verdict_lines", "write_design_report"]
