"""Fitness functions of the identification stages (Eqs 3.6, 3.18) and the NRMSE measure.

All functions are batched: ``model`` may carry any leading batch axes (one per CMA-ES
candidate) in front of the ``(n_channels, n_samples)`` axes of ``measured``, and the result has
the batch shape. Records are uniformly sampled, so the integrals of Eq 3.18 are sums (the time
step cancels in the ratios).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hbis.errors import ConfigError

__all__ = [
    "ChannelCentre",
    "channel_centre",
    "normalised_sse",
    "pooled_normalised_sse",
    "isolation_fitness",
    "mass_penalty",
    "superstructure_fitness",
    "superstructure_fitness_of_pooled",
    "nrmse",
]


def _pair(measured: np.ndarray, model: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked arrays and the energy of every measured channel."""
    measured = np.asarray(measured, dtype=float)
    model = np.asarray(model, dtype=float)
    if measured.ndim != 2:
        raise ConfigError(f"{what}: measured must have shape (n_channels, n_samples), got {measured.shape}")
    if model.ndim < 2 or model.shape[-1] != measured.shape[-1] or model.shape[-2] not in (1, measured.shape[0]):
        raise ConfigError(
            f"{what}: model shape {model.shape} does not match measured {measured.shape} "
            "(expected (..., n_channels or 1, n_samples))"
        )
    energy = np.einsum("ct,ct->c", measured, measured)
    zero = np.flatnonzero(~(energy > 0))
    if zero.size:
        raise ConfigError(f"{what}: measured channel {zero[0]} is identically zero; it cannot normalise an error")
    return measured, model, energy


@dataclass(frozen=True)
class ChannelCentre:
    """Decomposition of :func:`normalised_sse` for one history x compared with every channel.

    With the channel energies E_i, ``weight`` W = Σ 1/E_i and the weighted mean
    ``mean`` m̃ = Σ (m_i/E_i) / W,

    .. math:: \\sum_i |x - m_i|^2 / E_i = W |x - m̃|^2 + \\sum_i |m_i - m̃|^2 / E_i

    (the cross term vanishes by the choice of m̃); ``spread`` is the last sum, a property of
    the data alone.
    """

    mean: np.ndarray
    weight: float
    spread: float


def channel_centre(measured: np.ndarray, energy: np.ndarray | None = None) -> ChannelCentre:
    """:class:`ChannelCentre` of measured channels (n_channels, n_samples); ``energy``, their
    energies, when the caller has them."""
    measured = np.asarray(measured, dtype=float)
    if energy is None:
        energy = np.einsum("ct,ct->c", measured, measured)
        if not np.all(energy > 0):
            raise ConfigError(f"channel_centre: measured channel {int(np.argmin(energy > 0))} is identically zero; "
                              "it cannot normalise an error")
    W = float(np.sum(1.0 / energy))
    mean = (measured / energy[:, None]).sum(axis=0) / W
    return ChannelCentre(mean, W, float(np.sum(np.einsum("ct,ct->c", measured - mean, measured - mean) / energy)))


def normalised_sse(measured: np.ndarray, model: np.ndarray) -> np.ndarray:
    r"""Sum over channels of the channel-normalised squared error (one sum of Eq 3.6).

    .. math:: \sum_i \frac{(x^i_{exp} - x^i)^T (x^i_{exp} - x^i)}{(x^i_{exp})^T x^i_{exp}}

    Parameters
    ----------
    measured : ndarray, shape (n_channels, n_samples)
    model : ndarray, shape (..., n_channels, n_samples) or (..., 1, n_samples)
        A channel axis of length 1 compares one model history with every channel (the rigid
        superstructure of Eq 3.6).

    Returns
    -------
    ndarray, shape (...)
    """
    measured, model, energy = _pair(measured, model, "normalised_sse")
    if model.shape[-2] == 1 and measured.shape[0] > 1:
        # one history against every channel: one difference per candidate instead of n
        # (einsum, not BLAS, whose threads would compete with the workers; docs/identification.md)
        centre = channel_centre(measured, energy)
        d = model[..., 0, :] - centre.mean
        return centre.weight * np.einsum("...t,...t->...", d, d) + centre.spread
    err = np.sum((model - measured) ** 2, axis=-1)
    return np.sum(err / energy, axis=-1)


def pooled_normalised_sse(measured: np.ndarray, model: np.ndarray) -> np.ndarray:
    r"""Squared error pooled over channels, normalised by the pooled energy (one term of Eq 3.18).

    .. math:: \frac{\sum_i \int (x^i_{exp} - x^i)^2 dt}{\sum_i \int (x^i_{exp})^2 dt}

    Shapes as in :func:`normalised_sse`.
    """
    measured, model, _ = _pair(measured, model, "pooled_normalised_sse")
    return np.sum((model - measured) ** 2, axis=(-2, -1)) / np.sum(measured**2)


def isolation_fitness(
    u_measured: np.ndarray, v_measured: np.ndarray, u_model: np.ndarray, v_model: np.ndarray
) -> np.ndarray:
    """Stage-1 fitness, Eq 3.6: displacement and velocity errors normalised per channel.

    Parameters
    ----------
    u_measured, v_measured : ndarray, shape (n_floors, n_samples)
        Measured absolute displacements [m] and velocities [m/s] of every floor (GFL … 3FL).
    u_model, v_model : ndarray, shape (..., 1, n_samples) or (..., n_floors, n_samples)
        Simulated displacement and velocity; a channel axis of length 1 (the rigid model's
        ``u_b``) is compared with every floor, as Eq 3.6 does.

    Returns
    -------
    ndarray, shape (...)
    """
    return normalised_sse(u_measured, u_model) + normalised_sse(v_measured, v_model)


def mass_penalty(masses: np.ndarray, total_mass: np.ndarray | float) -> np.ndarray:
    """Total-mass penalty ``(m_s − Σ m_i)² / m_s²`` added to Eq 3.18 (Sec 3.5.2).

    Parameters
    ----------
    masses : ndarray, shape (..., n_floors)
        Floor masses [t].
    total_mass : float or ndarray, shape (...)
        Superstructure mass m_s [t] (a fixed value, or an identified parameter per candidate).
    """
    masses = np.asarray(masses, dtype=float)
    m_s = np.asarray(total_mass, dtype=float)
    if np.any(~(m_s > 0)):
        raise ConfigError(f"mass_penalty: total mass must be > 0, got {total_mass}")
    return (m_s - masses.sum(axis=-1)) ** 2 / m_s**2


def superstructure_fitness(
    v_measured: np.ndarray,
    a_measured: np.ndarray,
    v_model: np.ndarray,
    a_model: np.ndarray,
    masses: np.ndarray | None = None,
    total_mass: np.ndarray | float | None = None,
) -> np.ndarray:
    """Stage-2 fitness, Eq 3.18, plus the total-mass penalty when masses are given.

    Parameters
    ----------
    v_measured, a_measured : ndarray, shape (n_floors, n_samples)
        Measured relative (to the base) velocities [m/s] and accelerations [m/s²] of the floors
        above the base, over the fitted window (the first 2 s in Sec 3.5.2).
    v_model, a_model : ndarray, shape (..., n_floors, n_samples)
        Simulated relative velocities and accelerations.
    masses : ndarray, shape (..., n_floors), optional
        Candidate floor masses [t]; with ``total_mass`` adds :func:`mass_penalty`.
    total_mass : float or ndarray, optional

    Returns
    -------
    ndarray, shape (...)
    """
    return superstructure_fitness_of_pooled(pooled_normalised_sse(v_measured, v_model),
                                            pooled_normalised_sse(a_measured, a_model), masses, total_mass)


def superstructure_fitness_of_pooled(
    pooled_v: np.ndarray,
    pooled_a: np.ndarray,
    masses: np.ndarray | None = None,
    total_mass: np.ndarray | float | None = None,
) -> np.ndarray:
    """:func:`superstructure_fitness` from its two pooled terms (:func:`pooled_normalised_sse` of
    the velocities and of the accelerations), however they were computed.

    Parameters
    ----------
    pooled_v, pooled_a : ndarray, shape (...)
        Pooled normalised squared errors of the velocities and of the accelerations [-].
    masses, total_mass
        As in :func:`superstructure_fitness`.
    """
    f = np.asarray(pooled_v, dtype=float) + np.asarray(pooled_a, dtype=float)
    if (masses is None) != (total_mass is None):
        raise ConfigError("superstructure_fitness: give both masses and total_mass, or neither")
    if masses is not None:
        f = f + mass_penalty(masses, total_mass)
    return f


def nrmse(measured: np.ndarray, model: np.ndarray) -> np.ndarray:
    """Normalised RMS error ``100 · RMS(model − measured) / RMS(measured)`` in percent.

    Parameters
    ----------
    measured : ndarray, shape (..., n_samples)
    model : ndarray, broadcastable to ``measured``

    Returns
    -------
    ndarray, shape (...)
        One value per channel (the last axis is reduced).
    """
    measured = np.asarray(measured, dtype=float)
    model = np.asarray(model, dtype=float)
    try:
        diff = model - measured
    except ValueError as exc:
        raise ConfigError(f"nrmse: model shape {model.shape} does not fit measured {measured.shape}") from exc
    rms_meas = np.sqrt(np.mean(measured**2, axis=-1))
    if np.any(~(rms_meas > 0)):
        raise ConfigError("nrmse: a measured channel is identically zero")
    return 100.0 * np.sqrt(np.mean(diff**2, axis=-1)) / rms_meas
