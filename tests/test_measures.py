import math

import numpy as np
import pytest

from gazebench.envs.measures import EpisodeTracker, coverage, soft_spl, spl


def test_spl_hand_computed_episodes():
    # Anderson et al. 2018: S * l / max(p, l)
    assert spl(True, 3.0, 4.0) == pytest.approx(0.75)
    assert spl(True, 3.0, 3.0) == pytest.approx(1.0)
    assert spl(False, 3.0, 3.0) == 0.0
    # a path shorter than the geodesic (start already inside the success region) caps at 1
    assert spl(True, 2.0, 1.0) == pytest.approx(1.0)
    # mean over episodes, as eval reports it
    eps = [spl(True, 2.0, 4.0), spl(False, 1.0, 9.0), spl(True, 5.0, 5.0)]
    assert np.mean(eps) == pytest.approx((0.5 + 0.0 + 1.0) / 3)


def test_soft_spl_counts_progress_without_success():
    # started 4 m away, ended 1 m away, walked 6 m with a 4 m shortest path
    assert soft_spl(4.0, 1.0, 4.0, 6.0) == pytest.approx(0.75 * 4 / 6)
    assert soft_spl(4.0, 5.0, 4.0, 6.0) == 0.0  # moving away is no progress


def test_coverage_is_visited_over_reachable():
    assert coverage(10, 40) == pytest.approx(0.25)


def test_tracker_accumulates_path_and_collisions():
    t = EpisodeTracker()
    t.start(
        {
            "shortest_path_m": 0.5,
            "geodesic_m": 0.5,
            "reachable_cells": 10,
            "cell": (0, 0),
            "position": (0.0, 0.0),
        }
    )
    t.step(-0.01, {"position": (0.25, 0.0), "cell": (1, 0), "collided": False})
    t.step(-0.05, {"position": (0.25, 0.0), "cell": (1, 0), "collided": True})
    t.step(
        1.0,
        {
            "position": (0.5, 0.25),
            "cell": (2, 1),
            "collided": False,
            "success": True,
            "geodesic_m": 0.0,
        },
    )
    out = t.finish({"success": True, "geodesic_m": 0.0})
    assert out["length"] == 3
    assert out["collisions"] == 1
    assert out["path_length_m"] == pytest.approx(0.25 + math.hypot(0.25, 0.25))
    assert out["spl"] == pytest.approx(0.5 / max(out["path_length_m"], 0.5))
    assert out["coverage"] == pytest.approx(3 / 10)
    assert out["return"] == pytest.approx(0.94)
