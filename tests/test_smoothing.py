"""One-Euro smoothing of the 3D points (golem_addon.body.smoothing)."""

import math

import numpy as np
import pytest

from golem_addon.body.smoothing import (
    OneEuroFilter,
    OneEuroParams,
    PointSmoother,
    smooth_positions,
)
from golem_addon.tracking.types import BodyPoints, PartState

rng = np.random.default_rng(5)
FPS = 30.0


def test_reduces_noise_on_a_still_signal():
    t = np.arange(300) / FPS
    still = np.array([[0.1, -0.2, 1.6], [0.3, 0.0, 0.8], [-0.3, 0.0, 0.8], [0.1, 0.0, 0.04],
                      [-0.1, 0.0, 0.04]])
    noisy = still + rng.normal(0.0, 0.015, (len(t), 5, 3))
    out = smooth_positions(noisy, t)
    before = np.std(noisy[60:] - still, axis=0).mean()
    after = np.std(out[60:] - still, axis=0).mean()
    assert after < before / 2.0
    assert np.abs(out[60:].mean(axis=0) - still).max() < 0.005  # no bias
    # Without the speed term it is a plain 1 Hz low-pass: white noise shrinks by
    # sqrt(alpha / (2 - alpha)).
    plain = smooth_positions(noisy, t, min_cutoff=1.0, beta=0.0)
    alpha = 1.0 / (1.0 + FPS / (2.0 * math.pi))
    ratio = np.std(plain[60:] - still, axis=0).mean() / before
    assert ratio == pytest.approx(math.sqrt(alpha / (2.0 - alpha)), rel=0.15)


@pytest.mark.parametrize("speed", [0.3, 1.0, 2.5])
def test_follows_a_ramp_with_the_lag_the_adaptive_cutoff_predicts(speed):
    p = OneEuroParams()
    t = np.arange(120) / FPS
    x = np.zeros((len(t), 1, 3))
    x[:, 0, 0] = speed * t
    out = smooth_positions(x, t, p)
    lag = (x[-1, 0, 0] - out[-1, 0, 0]) / speed  # seconds behind, at steady state
    # A first-order recursive low-pass lags a ramp by exactly its time constant
    # 1 / (2 pi fc). One-Euro's cut-off is fc = min_cutoff + beta |dx|, with dx the
    # speed measured against the last *filtered* value, v (L + dt) / dt at steady state.
    dt = 1.0 / FPS
    expected = 0.05
    for _ in range(100):
        expected = 1.0 / (2.0 * math.pi * (p.min_cutoff + p.beta * speed * (expected + dt) / dt))
    assert lag == pytest.approx(expected, rel=0.02)
    assert lag < 0.1
    faster = smooth_positions(x, t, p, beta=4.0 * p.beta)
    assert (x[-1, 0, 0] - faster[-1, 0, 0]) / speed < lag  # more beta, less lag


def test_gaps_and_irregular_timestamps():
    f = OneEuroFilter(max_gap=0.5)
    a = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    f(a, 0.0)
    out = f(np.array([[np.nan, np.nan, np.nan], [1.0, 0.0, 0.0]]), 0.1)
    assert np.isnan(out[0]).all() and np.allclose(out[1], [1.0, 0.0, 0.0])
    # back after a short gap: continues from its state (smoothed towards the new value)
    out = f(np.array([[0.1, 0.0, 1.0], [1.0, 0.0, 0.0]]), 0.2)
    assert 0.0 < out[0, 0] < 0.1
    # after a long gap: restarts at the new value
    f(np.array([[np.nan] * 3, [1.0, 0.0, 0.0]]), 0.3)
    out = f(np.array([[2.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), 1.5)
    assert out[0, 0] == 2.0
    # a repeated or earlier timestamp gives the last output again
    again = f(np.array([[5.0, 0.0, 1.0], [5.0, 0.0, 0.0]]), 1.5)
    np.testing.assert_array_equal(again, out)
    # irregular steps reach the same steady state as regular ones
    times = np.cumsum(rng.uniform(0.01, 0.06, 200))
    x = np.zeros((200, 1, 3))
    x[50:, 0, 2] = 1.0
    out = smooth_positions(x, times)
    assert out[-1, 0, 2] == pytest.approx(1.0, abs=1e-3)


def test_parts_are_filtered_independently_and_points_keep_their_states():
    t = np.arange(50) / FPS
    x = rng.normal(size=(50, 5, 3))
    together = smooth_positions(x, t)
    for k in range(5):
        alone = smooth_positions(x[:, k:k + 1], t)
        np.testing.assert_allclose(together[:, k:k + 1], alone, atol=1e-12)
    sm = PointSmoother(min_cutoff=0.5, beta=1.0)
    assert sm.params.min_cutoff == 0.5 and sm.params.beta == 1.0
    states = np.array([0, 1, 2, 0, 0], dtype=np.int8)
    pos = x[0].copy()
    pos[2] = np.nan
    out = sm(BodyPoints(index=7, timestamp=0.0, positions=pos, states=states))
    assert out.index == 7 and np.array_equal(out.states, states)
    assert np.isnan(out.positions[2]).all() and out.states[2] == PartState.LOST
    assert pos is not out.positions
    with pytest.raises(ValueError, match="positive"):
        OneEuroParams(min_cutoff=0.0)


def _reference_one_euro(x, t, p):
    """Casiez et al.'s One-Euro per part (speed = norm of the velocity), plain Python."""
    out = np.full_like(x, np.nan)
    for k in range(x.shape[1]):
        prev = dprev = t_prev = None
        for i in range(len(t)):
            v = x[i, k]
            if np.isnan(v).any():
                continue
            if prev is None or t[i] - t_prev > p.max_gap:
                prev, dprev, t_prev = v.copy(), np.zeros(3), t[i]
                out[i, k] = v
                continue
            dt = t[i] - t_prev
            a_d = 1.0 / (1.0 + 1.0 / (2 * math.pi * p.d_cutoff * dt))
            dx = dprev + a_d * ((v - prev) / dt - dprev)
            fc = p.min_cutoff + p.beta * np.linalg.norm(dx)
            a = 1.0 / (1.0 + 1.0 / (2 * math.pi * fc * dt))
            prev, dprev, t_prev = prev + a * (v - prev), dx, t[i]
            out[i, k] = prev
    return out


def test_matches_the_reference_algorithm_with_gaps_and_jittery_clock():
    p = OneEuroParams()
    t = np.cumsum(rng.uniform(0.02, 0.05, 400))
    x = np.cumsum(rng.normal(0.0, 0.02, (400, 5, 3)), axis=0)
    x[50:60, 1] = np.nan  # short gap: continues
    x[100:140, 2] = np.nan  # long gap: restarts
    x[200:205] = np.nan  # everything lost
    x[rng.uniform(size=(400, 5)) < 0.05] = np.nan  # scattered misses
    np.testing.assert_allclose(smooth_positions(x, t, p), _reference_one_euro(x, t, p),
                               atol=1e-12)
