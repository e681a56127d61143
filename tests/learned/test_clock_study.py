"""The Brockett study's per-episode figures (`baselines.sb3.clock_study.summarize`) on rollouts
whose answers are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.sb3.clock_study import summarize  # noqa: E402


def test_summarize_tells_convergence_from_chatter():
    H = 10
    steps = 2 * H
    # episode 0 converges (error halves every step after H, inputs stop); episode 1 chatters
    # (constant error inside the ball, u1 alternating sign: steps - H - 1 reversals in [H, 2H])
    err = np.zeros((2, steps + 1))
    err[0] = np.r_[np.linspace(1.0, 0.04, H + 1), 0.04 * 0.5 ** np.arange(1, H + 1)]
    err[1] = np.r_[np.linspace(1.0, 0.03, H + 1), np.full(H, 0.03)]
    inside = err < 0.05
    u = np.zeros((2, steps, 2))
    u[0, :H, 0] = 1.0
    u[1, :, 0] = np.where(np.arange(steps) % 2 == 0, 0.5, -0.5)
    u[1, :, 1] = 0.2
    r = {"error": err, "inside": inside, "u": u, "alive": np.ones((2, steps + 1), dtype=bool), "u_max": np.array([2.0, 1.0])}
    s = summarize(r, H)
    per = s["per_episode"]
    assert per["error_at_H"] == pytest.approx([0.04, 0.03])
    assert per["error_at_2H"] == pytest.approx([0.04 * 0.5**H, 0.03])
    assert per["reversals_0_H"] == [0, H - 1]
    assert per["reversals_H_2H"] == [0, H - 1]
    assert per["input_activity_H_2H"] == pytest.approx([0.0, np.hypot(0.25, 0.2)])
    assert per["inside_at_H"] == [True, True] and per["share_inside_H_2H"] == [1.0, 1.0]
    assert s["share_error_decreased_2x"] == 0.5 and s["share_reversing_H_2H"] == 0.5
    assert s["success_at_H"] == s["success_at_2H"] == 1.0 and s["ended_early"] == 0


def test_an_episode_that_ends_early_counts_as_far_and_is_reported():
    H = 4
    err = np.full((2, 2 * H + 1), 0.01)
    alive = np.ones((2, 2 * H + 1), dtype=bool)
    alive[1, 6:] = False  # out of bounds after 6 steps
    r = {"error": err, "inside": err < 0.05, "u": np.zeros((2, 2 * H, 2)), "alive": alive, "u_max": np.ones(2)}
    r["inside"][1, 6:] = False
    s = summarize(r, H)
    assert s["ended_early"] == 1 and s["success_at_2H"] == 0.5 and s["success_at_H"] == 1.0
    assert s["per_episode"]["error_at_2H"] == [0.01, None] and s["per_episode"]["max_error_H_2H"] == [0.01, None]
    assert s["median_error_at_2H"] == float("inf")
