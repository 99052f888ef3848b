"""``quadland bench landing``: many closed-loop flights, randomized, in parallel.

Each trial flies the take-off → hover → soft-land mission of the demo on the
simulated camera and IMU only, with its own seed for: where the vehicle
starts (up to 0.25 m from the pad), where the pad lies and how it is turned,
the wind (mean up to 0.5 m/s, gusts of σ 0.2–0.7 m/s, peaks near 2 m/s) and
every sensor's noise. Trial ``k`` of seed ``s`` uses the seed ``s·100003 + k``,
so one trial can be replayed alone (:func:`trial_scenario`).

Figures: RMS landing error (x, y, total, in the landmark's frame), success
rate (landed upright within 0.1 m, touch-down ≤ 0.3 m/s), crashes
(touch-down > 1 m/s or tipped over), the flight's RMS estimation error per
axis, real-time factor and the onboard pipeline's share of one core.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

import cv2
import numpy as np

from quadland.bench import ProgressCallback
from quadland.bench.result import BenchResult
from quadland.config import model_from_data
from quadland.flight import fly
from quadland.sim.scenarios import Scenario, load_scenario

#: Thesis §6.3 (five real flights): 0.15 m RMS landing error per axis, and
#: estimation RMS 0.12, 0.11, 0.16 m.
REFERENCE = {
    "rms_landing_x_m": 0.15,
    "rms_landing_y_m": 0.15,
    "flight.rms_x_m": 0.12,
    "flight.rms_y_m": 0.11,
    "flight.rms_z_m": 0.16,
}
GOALS = {
    "rms_landing_m": 0.05,
    "success_rate": 0.99,
    "crashes": 0.0,
    "flight.rms_x_m": 0.05,
    "flight.rms_y_m": 0.05,
    "flight.rms_z_m": 0.05,
    "realtime_factor": 3.0,
    "onboard_cpu_fraction": 0.15,
}
GOAL_KINDS = {"success_rate": "min", "realtime_factor": "min"}

DEFAULT_TRIALS = 6
FULL_TRIALS = 200
MISSION_DURATION_S = 16.0


def trial_seed(seed: int, trial: int) -> int:
    return seed * 100003 + trial


def trial_scenario(seed: int, trial: int) -> Scenario:
    """The randomized scenario of one trial (deterministic in seed and trial)."""
    demo, _ = load_scenario("demo")
    rng = np.random.default_rng(trial_seed(seed, trial))
    data = demo.model_dump(mode="json")
    pad_xy = rng.uniform(-1.0, 1.0, 2)
    pad_yaw = float(rng.uniform(-math.pi, math.pi))
    start_radius, start_angle = 0.25 * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
    start = pad_xy + start_radius * np.array([math.cos(start_angle), math.sin(start_angle)])
    wind_heading = rng.uniform(0, 2 * math.pi)
    wind_speed = rng.uniform(0.0, 0.5)
    data["name"] = f"landing_trial_{trial}"
    data["seed"] = trial_seed(seed, trial)
    data["duration_s"] = MISSION_DURATION_S
    data["initial"] = {
        "position_m": [float(start[0]), float(start[1]), 0.0],
        "yaw_rad": float(rng.uniform(-math.pi, math.pi)),
    }
    data["world"]["ground"]["seed"] = int(rng.integers(2**31))
    data["world"]["markers"][0].update(position_m=pad_xy.tolist(), yaw_rad=pad_yaw)
    data["wind"] = {
        "mean_velocity": [wind_speed * math.cos(wind_heading), wind_speed * math.sin(wind_heading),
                          0.0],
        "gust_std": float(rng.uniform(0.2, 0.7)),
        "gust_time_constant": 2.0,
    }  # fmt: skip
    data["source"]["mission"] = [
        {"t": 0.5, "command": "take_off"},
        {"t": 8.0, "command": "soft_land"},
    ]
    return model_from_data(data, Scenario, f"landing trial {trial}")


def run_trial(seed: int, trial: int) -> dict[str, Any]:
    """Fly one trial; a plain dict so it crosses process boundaries cheaply."""
    cv2.setNumThreads(1)  # one trial, one core
    result = fly(trial_scenario(seed, trial))
    return {
        "trial": trial,
        "landed": result.landed,
        "success": result.success(),
        "crashed": result.crashed,
        "offset": result.landing_offset_m.tolist(),
        "error": result.landing_error_m,
        "touchdown": result.touchdown_speed_mps,
        "estimation_rms": result.estimation_rms_m.tolist(),
        "realtime_factor": result.realtime_factor,
        "onboard_cpu_fraction": result.onboard_cpu_fraction,
        "rejected_fixes": result.stats.fixes_rejected,
    }


def run(seed: int = 0, full: bool = False, progress: ProgressCallback | None = None) -> BenchResult:
    """Fly the trials on every local core and summarize them."""
    trials = FULL_TRIALS if full else DEFAULT_TRIALS
    workers = min(os.cpu_count() or 1, trials)
    outcomes: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_trial, seed, trial) for trial in range(trials)]
        for future in as_completed(futures):
            outcomes.append(future.result())
            if progress is not None:
                progress(len(outcomes), trials)
    outcomes.sort(key=lambda outcome: outcome["trial"])
    return summarize(seed, outcomes)


def summarize(seed: int, outcomes: list[dict[str, Any]]) -> BenchResult:
    landed = [o for o in outcomes if o["landed"]]
    offsets = np.array([o["offset"] for o in landed]) if landed else np.full((1, 2), np.nan)
    estimation = np.array([o["estimation_rms"] for o in outcomes])
    # Per-axis flight RMS over all trials: the root of the mean of the squares.
    flight_rms = np.sqrt(np.nanmean(np.square(estimation), axis=0))
    failures = [o["trial"] for o in outcomes if not o["success"]]
    metrics = {
        "rms_landing_m": float(np.sqrt(np.mean(np.sum(offsets**2, axis=1)))),
        "rms_landing_x_m": float(np.sqrt(np.mean(offsets[:, 0] ** 2))),
        "rms_landing_y_m": float(np.sqrt(np.mean(offsets[:, 1] ** 2))),
        "max_landing_error_m": float(np.max(np.hypot(offsets[:, 0], offsets[:, 1]))),
        "max_touchdown_mps": float(np.nanmax([o["touchdown"] for o in outcomes])),
        "success_rate": sum(o["success"] for o in outcomes) / len(outcomes),
        "crashes": float(sum(o["crashed"] for o in outcomes)),
        "flight.rms_x_m": float(flight_rms[0]),
        "flight.rms_y_m": float(flight_rms[1]),
        "flight.rms_z_m": float(flight_rms[2]),
        "realtime_factor": float(np.median([o["realtime_factor"] for o in outcomes])),
        "onboard_cpu_fraction": float(np.median([o["onboard_cpu_fraction"] for o in outcomes])),
    }
    notes = {
        "trials": f"{len(outcomes)} trials, seeds {trial_seed(seed, 0)}…"
        f"{trial_seed(seed, len(outcomes) - 1)}; replay one with "
        "quadland.bench.landing.trial_scenario(seed, k)",
        "timing": "medians over trials of CPU-time figures (one core per trial): "
        "realtime_factor = simulated s per CPU s of the whole loop, onboard_cpu_fraction = "
        "CPU s of perception + EKF + supervisor + control per simulated s",
        "thesis": "§6.3: five real flights, 0.15 m RMS landing error per axis",
    }
    if failures:
        notes["failed_trials"] = ", ".join(str(k) for k in failures)
    return BenchResult(
        suite="landing",
        seed=seed,
        metrics=metrics,
        reference=REFERENCE,
        goals=GOALS,
        goal_kinds=GOAL_KINDS,  # type: ignore[arg-type]
        notes=notes,
    )
