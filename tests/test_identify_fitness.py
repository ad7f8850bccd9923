"""Fitness functions against hand-computed values on small arrays."""

from __future__ import annotations

import numpy as np
import pytest

from hbis.errors import ConfigError
from hbis.identify.fitness import (
    isolation_fitness,
    mass_penalty,
    normalised_sse,
    nrmse,
    pooled_normalised_sse,
    superstructure_fitness,
)

U_MEAS = np.array([[1.0, 2.0], [2.0, 0.0]])  # 2 floors x 2 samples [m]
V_MEAS = np.array([[0.0, 1.0], [1.0, 1.0]])  # [m/s]
U_RIGID = np.array([[1.0, 1.0]])  # rigid model u_b, one history for all floors
V_RIGID = np.array([[0.5, 1.0]])


def test_eq_3_6_by_hand():
    # displacement: floor 0 err (1-1)^2 + (2-1)^2 = 1, energy 1 + 4 = 5 -> 0.2
    #               floor 1 err (2-1)^2 + (0-1)^2 = 2, energy 4 + 0 = 4 -> 0.5;  sum 0.7
    assert normalised_sse(U_MEAS, U_RIGID) == pytest.approx(0.7, abs=1e-15)
    # velocity: floor 0 err 0.5^2 + 0 = 0.25, energy 1 -> 0.25
    #           floor 1 err 0.5^2 + 0 = 0.25, energy 2 -> 0.125; sum 0.375
    assert normalised_sse(V_MEAS, V_RIGID) == pytest.approx(0.375, abs=1e-15)
    # Eq 3.6 = 0.7 + 0.375
    assert isolation_fitness(U_MEAS, V_MEAS, U_RIGID, V_RIGID) == pytest.approx(1.075, abs=1e-15)


def test_eq_3_6_batched_over_candidates():
    # candidate 0 = the hand case above; candidate 1 reproduces the records exactly (f = 0)
    u = np.stack([np.broadcast_to(U_RIGID, (2, 2)), U_MEAS])
    v = np.stack([np.broadcast_to(V_RIGID, (2, 2)), V_MEAS])
    np.testing.assert_allclose(isolation_fitness(U_MEAS, V_MEAS, u, v), [1.075, 0.0], atol=1e-15)


def test_eq_3_18_by_hand_with_mass_penalty():
    v_meas = np.array([[1.0, 2.0], [2.0, 0.0]])
    a_meas = np.array([[3.0, 0.0], [0.0, 4.0]])
    v_mod = np.ones((2, 2))
    a_mod = np.zeros((2, 2))
    # velocity, pooled: errors 0 + 1 + 1 + 1 = 3 over energy 1 + 4 + 4 + 0 = 9 -> 1/3
    assert pooled_normalised_sse(v_meas, v_mod) == pytest.approx(1 / 3, abs=1e-15)
    # acceleration: errors 9 + 16 = 25 over energy 25 -> 1
    # mass penalty: m = [1, 2] t, m_s = 4 t -> (4 - 3)^2 / 4^2 = 1/16
    assert mass_penalty(np.array([1.0, 2.0]), 4.0) == pytest.approx(1 / 16, abs=1e-15)
    f = superstructure_fitness(v_meas, a_meas, v_mod, a_mod, masses=np.array([1.0, 2.0]), total_mass=4.0)
    assert f == pytest.approx(1 / 3 + 1 + 1 / 16, abs=1e-15)
    # without masses: no penalty
    assert superstructure_fitness(v_meas, a_meas, v_mod, a_mod) == pytest.approx(4 / 3, abs=1e-15)
    # pooled (Eq 3.18) differs from per-channel normalisation (Eq 3.6):
    # per channel velocity: floor 0 err 1 / energy 5 = 0.2, floor 1 err 2 / energy 4 = 0.5 -> 0.7 != 1/3
    assert normalised_sse(v_meas, v_mod) == pytest.approx(0.7, abs=1e-15)


def test_nrmse_by_hand():
    # measured [3, 4]: RMS = sqrt((9 + 16)/2) = sqrt(12.5); model [3, 3]: diff [0, -1], RMS = sqrt(0.5)
    # NRMSE = 100 sqrt(0.5)/sqrt(12.5) = 100/5 = 20 %
    assert nrmse(np.array([3.0, 4.0]), np.array([3.0, 3.0])) == pytest.approx(20.0, abs=1e-12)
    out = nrmse(np.array([[3.0, 4.0], [1.0, -1.0]]), np.array([[3.0, 3.0], [1.0, -1.0]]))
    np.testing.assert_allclose(out, [20.0, 0.0], atol=1e-12)


def test_bad_inputs():
    with pytest.raises(ConfigError, match="channel 1 is identically zero"):
        normalised_sse(np.array([[1.0, 2.0], [0.0, 0.0]]), np.zeros((1, 2)))
    with pytest.raises(ConfigError, match="does not match"):
        normalised_sse(U_MEAS, np.zeros((3, 2)))
    with pytest.raises(ConfigError, match="does not match"):
        normalised_sse(U_MEAS, np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="both masses and total_mass"):
        superstructure_fitness(U_MEAS, U_MEAS, U_MEAS, U_MEAS, masses=np.ones(2))
    with pytest.raises(ConfigError, match="identically zero"):
        nrmse(np.zeros(3), np.ones(3))
