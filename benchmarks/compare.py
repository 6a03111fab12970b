"""Compare two campaign databases episode by episode: ``python -m benchmarks.compare A B``.

For a change that should not change results (an optimisation), prints how
many paired episodes are identical in every stored column (outcome, time,
path, closest approach, interventions, pings, detection ranges; floats to
1e-9), then per (experiment, setting, sonar, policy) the collisions of A and
B with their exact 95 % confidence intervals, the share of paired episodes
with the same outcome, and the exact McNemar p-value of the discordant pairs;
then whether every count of B lies inside A's interval.
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
from collections import defaultdict

from fewbeam.campaign.stats import clopper_pearson, mcnemar_exact

_KEY = "experiment, setting, setting_label, sonar, policy, map_id"
_VALUES = ("outcome, time_s, path_length_m, closest_approach_m, interventions, pings, "
           "first_detection_range_m")


def _rows(path: str) -> dict:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        return {tuple(r[:6]): r[6:] for r in db.execute(
            f"SELECT {_KEY}, {_VALUES} FROM episodes")}


def _same(x: tuple, y: tuple) -> bool:
    return all(abs(u - v) <= 1e-9 if isinstance(u, float) and isinstance(v, float) else u == v
               for u, v in zip(x, y, strict=True))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", help="campaign.sqlite of the reference run")
    parser.add_argument("after", help="campaign.sqlite of the run to check")
    args = parser.parse_args()
    rows_a, rows_b = _rows(args.before), _rows(args.after)
    a = {k: v[0] for k, v in rows_a.items()}
    b = {k: v[0] for k, v in rows_b.items()}
    common = sorted(set(a) & set(b))
    if not common:
        print("no episodes in common", file=sys.stderr)
        return 1
    groups = defaultdict(list)
    for key in common:
        groups[key[:5]].append(key)
    print(f"{len(common)} paired episodes ({len(a)} in A, {len(b)} in B); "
          f"{sum(a[k] == b[k] for k in common)} with the same outcome, "
          f"{sum(_same(rows_a[k], rows_b[k]) for k in common)} identical in every column")
    print(f"{'experiment':<8} {'setting':<22} {'sonar':<9} {'policy':<20} "
          f"{'A collisions [95 % CI]':>24} {'B collisions [95 % CI]':>24} same    p")
    outside = 0
    for group, keys in groups.items():
        n = len(keys)
        ca = [a[k] == "collision" for k in keys]
        cb = [b[k] == "collision" for k in keys]
        ka, kb = sum(ca), sum(cb)
        lo_a, hi_a = clopper_pearson(ka, n)
        lo_b, hi_b = clopper_pearson(kb, n)
        inside = lo_a <= kb / n <= hi_a
        outside += not inside
        p = mcnemar_exact(ca, cb).p_value
        print(f"{group[0]:<8} {group[2]:<22} {group[3]:<9} {group[4]:<20} "
              f"{ka:>6}/{n} [{lo_a * n:5.0f},{hi_a * n:5.0f}] {kb:>6}/{n} "
              f"[{lo_b * n:5.0f},{hi_b * n:5.0f}] {sum(a[k] == b[k] for k in keys) / n:5.1%} "
              f"{p:5.2f}{'' if inside else '  outside'}")
    print(f"{len(groups)} groups; B's collision count outside A's 95 % interval in {outside}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
