"""Repeatability of identification runs, cross-test statistics and derived isolation properties.

Three jobs, all plain functions on numbers:

* :func:`repeatability` — the "(k/n)" column of Tables 3.1, 3.3 and 3.6: how many of ``n``
  independent CMA-ES runs reached the best solution, judged on the parameters *and* on the
  fitness value.
* :func:`cross_test_statistics` — mean / standard deviation / coefficient of variation of the
  identified parameters across tests (last rows of Tables 3.3 and 3.6).
* :func:`isolation_properties` — the derived properties of Table 3.4 (Eqs 3.7–3.8) from the
  identified bilinear rubber bearing and Coulomb slider parameters.
* :func:`local_sensitivity` — curvature of a fitness at a solution and its weak directions
  (parameters that trade against each other, e.g. μ against ζ).

Units: kN, m, s, t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hbis.errors import ConfigError

__all__ = [
    "Repeatability",
    "repeatability",
    "CrossTestStatistics",
    "cross_test_statistics",
    "IsolationProperties",
    "isolation_properties",
    "kelly_damping_ratio",
    "LocalSensitivity",
    "local_sensitivity",
]


@dataclass(frozen=True)
class Repeatability:
    """How many runs reached the best solution.

    Attributes
    ----------
    n : int
        Number of runs.
    k_x : int
        Runs whose parameters lie within ``tol_x`` of the best run's, every parameter.
    k_f : int
        Runs whose fitness lies within ``tol_f`` (relative) of the best fitness.
    k : int
        Runs that satisfy both criteria; this is the reported "k/n".
    tol_x, tol_f : float
        The tolerances used.
    """

    n: int
    k_x: int
    k_f: int
    k: int
    tol_x: float
    tol_f: float

    def __str__(self) -> str:
        return f"{self.k}/{self.n}"


def repeatability(
    xs: np.ndarray,
    fs: np.ndarray,
    scale: np.ndarray,
    *,
    tol_x: float = 0.005,
    tol_f: float = 0.01,
    atol_f: float = 1e-12,
) -> Repeatability:
    """Count the runs that repeat the best solution (the "(k/n)" of Tables 3.3 and 3.6).

    Parameters
    ----------
    xs : ndarray, shape (n_runs, n_params)
        Final solution of every run, physical units.
    fs : ndarray, shape (n_runs,)
        Final fitness of every run.
    scale : ndarray, shape (n_params,)
        Width of the search range of every parameter (upper − lower bound). A parameter's
        distance is measured relative to ``|x_best|``; where ``|x_best|`` is below 0.1 % of the
        range (a parameter identified as zero, e.g. a damping ratio on its lower bound), the
        range is used instead, so that "0 vs 1e-9" counts as repeated.
    tol_x : float
        Relative distance allowed on every parameter (default 0.5 %).
    tol_f : float
        Relative fitness difference allowed (default 1 %).
    atol_f : float
        Absolute fitness floor, for optima with a fitness of zero.

    Returns
    -------
    Repeatability
    """
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    fs = np.asarray(fs, dtype=float).ravel()
    scale = np.asarray(scale, dtype=float).ravel()
    if xs.shape[0] != fs.size or xs.shape[1] != scale.size:
        raise ConfigError(
            f"repeatability: xs has shape {xs.shape}, fs {fs.shape}, scale {scale.shape}; "
            "expected (n_runs, n_params), (n_runs,), (n_params,)"
        )
    if tol_x <= 0 or tol_f < 0:
        raise ConfigError(f"repeatability: tol_x={tol_x} must be > 0 and tol_f={tol_f} >= 0")
    best = int(np.argmin(fs))
    x_best, f_best = xs[best], fs[best]
    ref = np.where(np.abs(x_best) < 1e-3 * scale, scale, np.abs(x_best))
    same_x = np.all(np.abs(xs - x_best) <= tol_x * ref, axis=1)
    same_f = np.abs(fs - f_best) <= tol_f * abs(f_best) + atol_f
    return Repeatability(
        n=int(fs.size),
        k_x=int(same_x.sum()),
        k_f=int(same_f.sum()),
        k=int((same_x & same_f).sum()),
        tol_x=float(tol_x),
        tol_f=float(tol_f),
    )


@dataclass(frozen=True)
class CrossTestStatistics:
    """Statistics of identified parameters across tests (Table 3.3 / 3.6 last rows).

    Attributes
    ----------
    names : tuple of str
    mean, std : tuple of float
        Mean and sample standard deviation (ddof = 1), in the parameters' units.
    cov : tuple of float
        Coefficient of variation std/|mean| (a ratio, not percent); nan where the mean is 0.
    n_tests : int
    """

    names: tuple[str, ...]
    mean: tuple[float, ...]
    std: tuple[float, ...]
    cov: tuple[float, ...]
    n_tests: int


def cross_test_statistics(names: tuple[str, ...], values: np.ndarray) -> CrossTestStatistics:
    """Mean, sample standard deviation and c.o.v. of parameters identified on several tests.

    Parameters
    ----------
    names : tuple of str, length n_params
    values : ndarray, shape (n_tests, n_params)

    Returns
    -------
    CrossTestStatistics
    """
    values = np.atleast_2d(np.asarray(values, dtype=float))
    if values.shape[1] != len(names):
        raise ConfigError(f"cross_test_statistics: {len(names)} names for {values.shape[1]} columns")
    if values.shape[0] < 2:
        raise ConfigError(f"cross_test_statistics: needs at least 2 tests, got {values.shape[0]}")
    mean = values.mean(axis=0)
    std = values.std(axis=0, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = np.where(mean != 0, std / np.abs(mean), np.nan)
    return CrossTestStatistics(
        names=tuple(names),
        mean=tuple(mean.tolist()),
        std=tuple(std.tolist()),
        cov=tuple(cov.tolist()),
        n_tests=int(values.shape[0]),
    )


@dataclass(frozen=True)
class IsolationProperties:
    """Derived properties of the identified isolation system (Table 3.4, Eqs 3.7).

    Attributes
    ----------
    D_y : float
        Yield displacement Q/(k0 − k1) [m].
    k_eff : float
        Effective (secant) stiffness of one bearing at amplitude D, Q/D + k1 [kN/m].
    T_0, T_eff, T_1 : float
        Periods 2π√(m/Σk) with k0, k_eff, k1 of all bearings [s].
    f_0, f_eff, f_1 : float
        The corresponding frequencies [Hz].
    W_D_rubber : float
        Energy dissipated per cycle by all rubber bearings, n·4Q(D − D_y) [kN·m].
    W_D_sliders : float
        Energy dissipated per cycle by the sliders, 4μND [kN·m].
    zeta_rubber, zeta_sliders, zeta_eq : float
        Equivalent damping ratios W_D/(2π n k_eff D²) and their sum (ratios, not percent).
    """

    D_y: float
    k_eff: float
    T_0: float
    T_eff: float
    T_1: float
    f_0: float
    f_eff: float
    f_1: float
    W_D_rubber: float
    W_D_sliders: float
    zeta_rubber: float
    zeta_sliders: float
    zeta_eq: float


def isolation_properties(
    *,
    m: float,
    k0: float,
    k1: float,
    Q: float,
    mu: float,
    D: float,
    N: float = 13_900.0,
    n_bearings: int = 16,
) -> IsolationProperties:
    """Table 3.4 quantities from identified isolation parameters (Eqs 3.7a–f).

    Parameters
    ----------
    m : float
        Mass of the isolated building [t].
    k0, k1 : float
        Elastic and post-elastic stiffness of one rubber bearing [kN/m].
    Q : float
        Characteristic strength of one rubber bearing [kN].
    mu : float
        Slider friction coefficient (a ratio, 0.0113 for 1.13 %).
    D : float
        Displacement amplitude of the cycle, e.g. the release displacement u0 [m].
    N : float
        Vertical load on the sliders [kN] (13,900 kN for Augusta, Sec 3.4.2).
    n_bearings : int
        Number of rubber bearings (16 for Augusta).

    Returns
    -------
    IsolationProperties

    Notes
    -----
    Eq 3.7d prints ``W_D^SB`` twice; the first is the rubber bearings' ``W_D^RB``. Eq 3.7a is
    valid for D ≥ D_y (a cycle that yields).
    """
    for name, value in (("m", m), ("k0", k0), ("k1", k1), ("Q", Q), ("D", D), ("N", N)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"isolation_properties: {name} = {value} must be finite and > 0")
    if not k0 > k1:
        raise ConfigError(f"isolation_properties: k0 = {k0} must exceed k1 = {k1}")
    if not (math.isfinite(mu) and mu >= 0):
        raise ConfigError(f"isolation_properties: mu = {mu} must be finite and >= 0")
    D_y = Q / (k0 - k1)
    k_eff = Q / D + k1
    T_0 = 2 * math.pi * math.sqrt(m / (n_bearings * k0))
    T_eff = 2 * math.pi * math.sqrt(m / (n_bearings * k_eff))
    T_1 = 2 * math.pi * math.sqrt(m / (n_bearings * k1))
    W_rb = n_bearings * 4 * Q * (D - D_y)
    W_sb = 4 * mu * N * D
    denom = 2 * math.pi * n_bearings * k_eff * D**2
    return IsolationProperties(
        D_y=D_y,
        k_eff=k_eff,
        T_0=T_0,
        T_eff=T_eff,
        T_1=T_1,
        f_0=1 / T_0,
        f_eff=1 / T_eff,
        f_1=1 / T_1,
        W_D_rubber=W_rb,
        W_D_sliders=W_sb,
        zeta_rubber=W_rb / denom,
        zeta_sliders=W_sb / denom,
        zeta_eq=(W_rb + W_sb) / denom,
    )


def kelly_damping_ratio(k0: float, k1: float, Q: float, D: float) -> tuple[float, float]:
    """Equivalent damping of a bilinear bearing and its maximum over D (Eq 3.8).

    Returns ``(zeta, zeta_max)`` with ``zeta = (2a/π)(y − 1)/((y + a) y)``, ``y = D/D_y``,
    ``a = k0/k1 − 1``, and ``zeta_max = (2a/π)/(2√(1 + a) + 2 + a)`` at ``y = 1 + √(1 + a)``.

    Notes
    -----
    Eq 3.8 prints the prefactor as 2α/π with α = k0/k1; the identity with Eq 3.7e
    (ζ = 4Q(D − D_y)/(2π k_eff D²)) holds only with ``a = k0/k1 − 1`` in the prefactor and in
    Eq 3.8b, which is what is implemented (the tests check the identity).
    """
    if not (k0 > k1 > 0 and Q > 0 and D > 0):
        raise ConfigError(f"kelly_damping_ratio: need k0 > k1 > 0, Q > 0, D > 0; got {k0}, {k1}, {Q}, {D}")
    a = k0 / k1 - 1
    y = D / (Q / (k0 - k1))
    zeta = 2 * a / math.pi * (y - 1) / ((y + a) * y)
    zeta_max = 2 * a / math.pi / (2 * math.sqrt(1 + a) + 2 + a)
    return zeta, zeta_max


@dataclass(frozen=True)
class LocalSensitivity:
    """Curvature of the fitness at a solution, in the search's normalised coordinates.

    Attributes
    ----------
    names : tuple of str
    hessian : ndarray, shape (n, n)
        Finite-difference Hessian of the fitness with respect to the normalised coordinates
        (each parameter's bound range, or log range, mapped to [0, 1]).
    eigenvalues : ndarray, shape (n,)
        Ascending.
    directions : ndarray, shape (n, n)
        Unit eigenvectors as columns, in normalised coordinates.
    f0 : float
        Fitness at the stencil centre.
    """

    names: tuple[str, ...]
    hessian: np.ndarray
    eigenvalues: np.ndarray
    directions: np.ndarray
    f0: float

    def weak_directions(self, ratio: float = 1e-3) -> tuple[str, ...]:
        """Directions whose curvature is below ``ratio`` times the largest, described by their
        components above 0.2 (e.g. ``"+0.71 mu -0.70 zeta"``): parameters that trade against
        each other, or (one component) a parameter the fitness barely sees."""
        top = max(float(self.eigenvalues.max()), 1e-300)
        out = []
        for lam, vec in zip(self.eigenvalues, self.directions.T):
            if lam < ratio * top:
                vec = vec * np.sign(vec[np.argmax(np.abs(vec))])
                parts = [f"{c:+.2f} {n}" for c, n in zip(vec, self.names) if abs(c) > 0.2]
                out.append(" ".join(parts))
        return tuple(out)


def local_sensitivity(evaluate, space, x, step: float = 1e-3) -> LocalSensitivity:
    """Hessian of a batched fitness at ``x`` and its eigen-directions (weak identifiability).

    Central differences with step ``step`` in the normalised coordinates of ``space``
    (:class:`~hbis.identify.cmaes.ParameterSpace`), all 2n² + 1 points in one ``evaluate`` call. A
    parameter closer than ``step`` to a bound has its stencil centred ``step`` inside the bound, so
    every evaluated point is feasible.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(X) -> f`` as for :func:`~hbis.identify.cmaes.minimize`.
    space : ParameterSpace
    x : sequence of float
        Solution (physical units), e.g. ``IdentificationResult.best_x``.
    step : float
        Finite-difference step as a fraction of the (log) bound range.

    Returns
    -------
    LocalSensitivity
    """
    if not 0 < step < 0.25:
        raise ConfigError(f"local_sensitivity: step = {step} must be in (0, 0.25)")
    n = space.n
    z0 = np.clip(space.to_unit(np.asarray(x, dtype=float)), step, 1 - step)
    eye = np.eye(n) * step
    pts = [z0]
    for i in range(n):
        pts += [z0 + eye[i], z0 - eye[i]]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    for i, j in pairs:
        pts += [z0 + eye[i] + eye[j], z0 + eye[i] - eye[j], z0 - eye[i] + eye[j], z0 - eye[i] - eye[j]]
    F = np.asarray(evaluate(space.from_unit(np.array(pts))), dtype=float)
    if F.shape != (len(pts),) or not np.all(np.isfinite(F)):
        raise ConfigError(f"local_sensitivity: evaluate returned shape {F.shape} or non-finite values")
    f0 = F[0]
    H = np.empty((n, n))
    for i in range(n):
        H[i, i] = (F[1 + 2 * i] - 2 * f0 + F[2 + 2 * i]) / step**2
    base = 1 + 2 * n
    for k, (i, j) in enumerate(pairs):
        pp, pm, mp, mm = F[base + 4 * k: base + 4 * k + 4]
        H[i, j] = H[j, i] = (pp - pm - mp + mm) / (4 * step**2)
    lam, vec = np.linalg.eigh(H)
    return LocalSensitivity(names=tuple(space.names), hessian=H, eigenvalues=lam, directions=vec, f0=float(f0))
