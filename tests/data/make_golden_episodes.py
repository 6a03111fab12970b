"""Regenerate ``golden_episodes.json``: stored episodes that a change must reproduce exactly.

Run ``python tests/data/make_golden_episodes.py`` only when a change of the
model is *meant* to change episodes, and say so in the commit.  The cases span
every policy, the three presets, navigation noise (which draws from the motion
stream), the steady echo model, obstacle sizes and a low altitude; a few are
recorded, so that the history a figure is drawn from is pinned too.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np

from fewbeam.episode import run_episode
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.vehicle import VehicleConfig
from fewbeam.world import Environment, WorldConfig

NOISY = dict(surge_bias_m_s=0.3, surge_noise_m_s=0.2, yaw_rate_bias_rad_s=0.005,
             yaw_rate_noise_rad_s=0.01)

CASES = {
    # name: (sonar preset, scenario keywords as plain data, policies, map seeds)
    "default": ("single", {}, ("auto", "oracle", "never-avoid"), (0, 1, 2, 3, 4)),
    "three": ("three", {}, ("auto", "single-beam-reaction"), (0, 1, 2, 3, 4)),
    "three-fan": ("three-fan", {}, ("auto",), (0, 1, 2, 3, 4, 5)),
    "single-expected-loss": ("single", {}, ("expected-loss",), (5, 6, 7)),
    "three-noisy": ("three", {"vehicle": NOISY, "world": {"n_obstacles": 20}},
                    ("auto", "oracle"), (10, 11, 12)),
    "fan-radius-4": ("three-fan", {"world": {"radius_m": 4.0}}, ("auto",), (20, 21, 22)),
    "three-altitude-10": ("three", {"truth": {"altitude_m": 10.0}}, ("auto",), (30, 31, 32)),
    "single-surge-bias": ("single", {"vehicle": {"surge_bias_m_s": 1.0}}, ("auto",),
                          (40, 41, 42)),
    "three-steady": ("three", {"steady": True}, ("auto",), (50, 51, 52)),
    "single-noisy": ("single", {"vehicle": NOISY}, ("auto",), (70, 71, 72)),
    "fan-reaction": ("three-fan", {}, ("single-beam-reaction",), (80, 81, 82)),
    "empty": ("three", {"world": {"n_obstacles": 0}}, ("auto", "oracle"), (60,)),
}

RECORDED = {("three", "auto", 0), ("default", "auto", 1), ("three-fan", "auto", 2)}
"""(case, policy, map seed) episodes whose history is pinned (digests and summaries) too."""


def scenario(sonar: str, spec: dict) -> Scenario:
    s = preset(sonar)
    if spec.get("steady"):
        s = dataclasses.replace(s, target_fluctuation="steady")
    return Scenario.build(s, world=WorldConfig(**spec.get("world", {})),
                          truth=Environment(**spec.get("truth", {})),
                          vehicle=VehicleConfig(**spec.get("vehicle", {})))


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


SUMMARY_RTOL = 1e-6
"""Relative tolerance of a :func:`summary`.  Beliefs and pings go through float32 kernels
that numba compiles for the host processor.  On an AMD EPYC (AVX2) the digests of the
recorded beliefs and pings of all three recorded episodes differed from those stored on
an Intel Xeon, while every outcome, time, pose, action and position matched to the bit;
how far the values differed could not be told from a digest.  Any change of the model
moves these sums by far more than 1e-6."""


def summary(*arrays) -> list[float]:
    """Σx, Σx², Σ ln x and Σ (k/n)·ln x over the arrays' values x_k in order (k = 1 … n):
    the logarithms weigh the small values too, the last one their order (a mirrored
    sector, swapped beams or reordered pings change it).  x ≤ 1e-300 counts as 1e-300."""
    x = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in arrays])
    log = np.log(np.maximum(x, 1e-300))
    order = np.arange(1, x.size + 1) / x.size
    return [float(x.sum()), float((x * x).sum()), float(log.sum()), float((order * log).sum())]


def history_digest(history: dict) -> dict:
    """Digests of what a figure is drawn from: poses, actions, positions (exact), beliefs
    and pings (:func:`summary`, to :data:`SUMMARY_RTOL`)."""
    beliefs = [b for b in history["belief"] if b is not None]
    pings = [p.intensity for p in history["ping"] if p is not None]
    return {"steps": len(history["time_s"]),
            "time_s": digest(history["time_s"]),
            "pose": digest([tuple(p) for p in history["pose"]]),
            "belief": summary(*beliefs) if beliefs else None,
            "ping": summary(*pings) if pings else None,
            "action": list(history["action"]),
            "positions": digest(*history["positions"])}


def episode(sc, policy_name, seed, *, record=False):
    obstacles = sc.obstacles(seed)
    return run_episode(sc, sc.policy(policy_name), obstacles, np.random.default_rng([seed, 1]),
                       np.random.default_rng([seed, 2]), record=record)


def as_record(result) -> dict:
    return {"outcome": result.outcome, "time_s": result.time_s.hex(),
            "path_length_m": float(result.path_length_m).hex(),
            "closest_approach_m": float(result.closest_approach_m).hex(),
            "interventions": int(result.interventions), "pings": int(result.pings),
            "first_detection_range_m": [None if math.isnan(d) else float(d).hex()
                                        for d in result.first_detection_range_m]}


def main() -> None:
    out = {"cases": {}, "episodes": []}
    for name, (sonar, spec, policies, seeds) in CASES.items():
        out["cases"][name] = {"sonar": sonar, "spec": spec}
        sc = scenario(sonar, spec)
        for policy in policies:
            for seed in seeds:
                row = {"case": name, "policy": policy, "map_seed": seed,
                       **as_record(episode(sc, policy, seed))}
                if (name, policy, seed) in RECORDED:
                    recorded = episode(sc, policy, seed, record=True)
                    row["history"] = history_digest(recorded.history)
                out["episodes"].append(row)
                print(name, policy, seed, row["outcome"], row["pings"])
    path = Path(__file__).with_name("golden_episodes.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{len(out['episodes'])} episodes -> {path}")


if __name__ == "__main__":
    main()
