"""Synthetic release tests with one injected effect, for the loop's injection tests and benchmark.

Two release tests (different amplitude and rubber stiffness, as the twins) are simulated by the
engine from a declared model (the twins' superstructure, one isolation per test) with one effect
injected, and noise like the twins' is added (accelerometers 2 mg white, displacement 0.05 mm,
velocity 1e-4 m/s, push force 0.5 %); the loop starts from perturbed stage-1 values. The
injected forms are *not* the library's candidates where the family has another law (two
velocity-friction groups of different transition speeds, three rubber groups, two Maxwell
branches, a stiffening onset of another shape), and their parameters are drawn at random within
the family's range, at three sizes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.linalg import eigh

from hbis.engine import Release
from hbis.identify.datasets import IsolationData
from hbis.identify.stage1 import IsolationParameters
from hbis.identify.stage2 import ModalSuperstructure
from hbis.loop.release.diagnose import BaseModel, fit_model, heldout_errors
from hbis.loop.release.effects import AppliedEffect, ReleaseEffect, simulate_channels, superstructure_scale, with_node
from hbis.model import BilinearBearing, StiffeningSpring, VelocityDependentSliders, ViscousDamper
from hbis.model.sensors import SensorEffect

@dataclasses.dataclass(frozen=True)
class Specimen:
    """A building the synthetic tests are made on.

    Attributes
    ----------
    superstructure : ModalSuperstructure
        At the building mass ``mass_t`` (λ = 1).
    mass_t : float
        Building mass [t].
    slider_load_kN : float
        Total axial load on the sliders [kN].
    tests : tuple
        Two tests: (id, u0 [m], k0, k1 [kN/m per bearing], Q [kN], μ, ζ); ζ = 0 as in the twins'
        declared model, whose isolation has no viscous damper.
    """

    superstructure: ModalSuperstructure
    mass_t: float
    slider_load_kN: float
    tests: tuple


def shear_frame(masses_t, storey_kN_per_m, damping) -> ModalSuperstructure:
    """Modal superstructure of a shear frame (fixed-base modes from its eigenproblem, roof-normalised):
    higher modes that are not stage 2's node-pattern completion."""
    k = np.asarray(storey_kN_per_m, dtype=float)
    n = k.size
    K = np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    w2, phi = eigh(K, np.diag(masses_t))
    return ModalSuperstructure(np.asarray(masses_t, dtype=float), np.sqrt(w2) / (2 * math.pi),
                               np.asarray(damping, dtype=float), phi / phi[n - 1])


#: The Augusta twins' declared model (truth.json "declared_model", 2400 t) and their test matrix.
AUGUSTA = Specimen(
    ModalSuperstructure(np.array([733.3, 589.5, 279.6]), np.array([4.1, 12.8, 19.9]),
                        np.array([0.0352, 0.0697, 0.028]),
                        np.array([[0.452, -0.713, 0.638], [0.812, -0.09, -1.026], [1.0, 1.0, 1.0]])),
    2400.0, 13_900.0,
    (("A", 0.105, 2116.0, 600.0, 40.2, 0.0113, 0.0), ("B", 0.09, 2350.0, 640.0, 38.0, 0.0105, 0.0)))
#: Another building, for the generalisation runs: half the mass, a softer frame (3.0, 6.8, 9.5 Hz),
#: a larger floor share (74 %), other rubber, friction and pushes.
LIGHT = Specimen(
    shear_frame([380.0, 300.0, 170.0], [5.0e5, 3.9e5, 2.3e5], [0.03, 0.05, 0.04]),
    1150.0, 6_000.0,
    (("A", 0.13, 1100.0, 260.0, 17.0, 0.0085, 0.0), ("B", 0.075, 1250.0, 300.0, 15.5, 0.0095, 0.0)))
SPECIMENS = {"augusta": AUGUSTA, "light": LIGHT}
CHANNELS = ("GFL-25X", "1FL-25X", "2FL-25X", "3FL-X")
DT = 0.002
SAMPLES = 1600
SIZES = ("small", "medium", "large")


def _size(rng, lo: float, hi: float, size: str) -> float:
    """A value in the third of [lo, hi] (log-uniform) that ``size`` names."""
    k = SIZES.index(size)
    a, b = math.log(lo), math.log(hi)
    return float(math.exp(a + (b - a) * (k + rng.uniform()) / 3))


def _two_speed_friction(rng, size):
    ratio = 1 - _size(rng, 0.15, 0.6, size)
    v1, v2 = rng.uniform(0.005, 0.015), rng.uniform(0.05, 0.12)

    def inject(b):
        s = b.sliders[0]
        half = s.axial_load_kN / 2
        return dataclasses.replace(b, sliders=(VelocityDependentSliders(ratio * s.mu, s.mu, v1, half),
                                               VelocityDependentSliders(ratio * s.mu, s.mu, v2, half)))
    return inject, {"mu_min_ratio": ratio, "v_ref_mps": (v1, v2)}


def _breakaway(rng, size):
    r = 1 + _size(rng, 0.3, 1.5, size)

    def inject(b):
        s = b.sliders[0]
        return dataclasses.replace(b, sliders=(VelocityDependentSliders(s.mu, s.mu, 1.0, s.axial_load_kN,
                                                                        mu_static=r * s.mu),))
    return inject, {"mu_static_ratio": r}


def _three_rubber_groups(rng, size):
    f = _size(rng, 0.1, 0.4, size)
    r1, r2 = rng.uniform(0.2, 0.5), rng.uniform(2.0, 4.0)

    def inject(b):
        g = b.bearings[0]
        groups = [(1 - 2 * f, 1.0), (f, r1), (f, r2)]
        return dataclasses.replace(b, bearings=tuple(
            BilinearBearing(g.k0 * w, g.k1 * w, r * g.u_y * (g.k0 - g.k1) * w, g.count) for w, r in groups))
    return inject, {"fraction": 2 * f, "uy_ratios": (r1, r2)}


def _two_maxwell(rng, size):
    kappa = _size(rng, 0.05, 0.6, size)
    t1, t2 = rng.uniform(0.05, 0.2), rng.uniform(0.5, 2.0)

    def inject(b):
        k1 = sum(g.k1 * g.count for g in b.bearings)
        for tau in (t1, t2):
            km = 0.5 * kappa * k1
            b = with_node(b, 0, 1e-5 * b.total_mass, km, 0.0, tau * km)
        return b
    return inject, {"stiffness_ratio": kappa, "tau_s": (t1, t2)}


def _stiffening(rng, size):
    # the trilinear backbone (n = 1) or a steep onset (n = 3): not the candidate's n = 2
    n = float(rng.choice([1.0, 3.0]))
    kappa, onset = _size(rng, 0.15, 1.5, size), float(rng.uniform(0.03, 0.06))

    def inject(b):
        k1 = sum(g.k1 * g.count for g in b.bearings)
        return dataclasses.replace(b, springs=b.springs + (StiffeningSpring(kappa * k1, onset, n),))
    return inject, {"stiffness_ratio": kappa, "onset_m": onset, "exponent": n}


def _dof(level: int | None = None):
    """A DOF on ``level`` (None: the roof, whatever the building's height)."""
    def make(rng, size):
        beta = _size(rng, 0.003, 0.03, size)
        f, z = rng.uniform(1.5, 6.0), rng.uniform(0.01, 0.05)

        def inject(b):
            m = beta * b.total_mass
            w = 2 * math.pi * f
            at = b.superstructure.n_floors if level is None else level
            return with_node(b, at, m, m * w * w, 2 * z * m * w, 0.0)
        return inject, {"mass_ratio": beta, "freq_hz": f, "zeta_a": z}
    return make


def _damping(rng, size):
    zb = _size(rng, 0.004, 0.03, size)

    def inject(b):
        k = sum(g.k_e for g in b.bearings)
        return dataclasses.replace(b, dampers=b.dampers + (ViscousDamper(2 * zb * math.sqrt(k * b.total_mass)),))
    return inject, {"zeta_b": zb}


def _gain_lag(channel):
    def make(rng, size):
        g = 1 + rng.choice([-1, 1]) * _size(rng, 0.03, 0.15, size)
        lag = float(rng.uniform(0.002, 0.008))
        return SensorEffect(channel, g, lag), {"gain": g, "lag_s": lag}
    return make


def _offset(channel, unit_scale):
    def make(rng, size):
        o = float(rng.choice([-1, 1]) * _size(rng, 0.02, 0.2, size) * unit_scale)
        return SensorEffect(channel, offset=o), {"offset": o}
    return make


#: family → (maker(rng, size) -> (building transform or SensorEffect, truth values), candidate names)
FAMILIES = {
    "friction.velocity": _two_speed_friction,
    "friction.breakaway": _breakaway,
    "rubber.smooth_hysteresis": _three_rubber_groups,
    "rubber.viscoelastic": _two_maxwell,
    "rubber.stiffening": _stiffening,
    "structure.dof": _dof(),
    "structure.damping": _damping,
    "sensor.gain_lag": _gain_lag("3FL-X"),
    "sensor.offset": _offset("u_b", 0.01),
}


def declared_isolation(test, m: float, n_kn: float) -> IsolationParameters:
    """The declared isolation of one test row (id, u0 m, k0, k1 kN/m per bearing, Q kN, μ[, ζ]) of a
    building of mass ``m`` [t] on sliders of load ``n_kn`` [kN]."""
    _, _, k0, k1, q, mu, *zeta = test
    return IsolationParameters(k0 / m, k1 / m, q / m, mu * n_kn / m, zeta[0] if zeta else 0.0, m=m)


def injected_effect(inject, family: str | None) -> ReleaseEffect:
    """A :data:`FAMILIES` injection (a building transform, a SensorEffect, or None for declared
    effects only) as a candidate without parameters: the generator's own model in a fit."""
    if isinstance(inject, SensorEffect):
        def sense(ch, _values, dt):
            return {**ch, inject.channel: inject.apply(ch[inject.channel], dt)}
        return ReleaseEffect("injected", family, "the injected effect", (), sense=sense, channel=inject.channel)
    return ReleaseEffect("injected", family or "base", "the injected effect", (),
                         augment=lambda b, _v: inject(b) if inject is not None else b)


def synthetic(family: str | None, size: str = "medium", seed: int = 3, specimen: Specimen = AUGUSTA,
              inject=None):
    """(base model, [IsolationData A, B], stage-1 starts, truth) with one injected effect of
    ``family`` (None: declared effects only) on ``specimen``'s two tests; or with ``inject``, a
    building transform given by the caller (``family`` None)."""
    rng = np.random.default_rng(seed)
    inject, truth = (FAMILIES[family](rng, size) if family else (inject, {}))
    base = BaseModel(specimen.superstructure, 1.0)
    M, N = specimen.mass_t, specimen.slider_load_kN
    data, start = [], {}
    names = {"disp0": "u_b", "vel0": "v_b", **{f"acc{i}": c for i, c in enumerate(CHANNELS)}}
    for test in specimen.tests:
        tid, u0, k0, k1, Q, mu, _ = test
        b = base.building(declared_isolation(test, M, N))
        if inject is not None and not isinstance(inject, SensorEffect):
            b = inject(b)
        levels = {f"{q}{i}": (q, i) for q in ("disp", "vel", "acc") for i in range(4)}
        ch = simulate_channels([b], u0, DT, SAMPLES, levels)
        sim = {name: ch[name][0] for name in levels}
        if isinstance(inject, SensorEffect):
            key = {v: k for k, v in names.items()}[inject.channel]
            sim[key] = inject.apply(sim[key], DT)
        disp = np.vstack([sim[f"disp{i}"] for i in range(4)])
        vel = np.vstack([sim[f"vel{i}"] for i in range(4)])
        acc = np.vstack([sim[f"acc{i}"] for i in range(4)])
        disp[0] += 5e-5 * rng.standard_normal(SAMPLES)
        vel[0] += 1e-4 * rng.standard_normal(SAMPLES)
        acc += 2e-3 * 9.80665 * rng.standard_normal(acc.shape)
        push = Release(u0).push_force(b) * (1 + 0.005 * rng.standard_normal())
        data.append(IsolationData(tid, DT, disp, vel, acc, u0, push, CHANNELS))
        wrong = np.array([1.05, 0.95, 1.05, 0.95, 1.0])
        r = np.array([k0 / M, k1 / M, Q / M, mu * N / M, 0.01]) * wrong
        start[tid] = IsolationParameters(*r, m=0.97 * M)
    return base, data, start, truth


def injected_heldout(family: str, size: str, seed: int, specimen: Specimen, base: BaseModel, data, start) -> float:
    """Held-out error [%] of the injected model itself on :func:`synthetic`'s tests: the training
    test at its declared isolation with the injected effect, the held-out test's isolation
    refitted from the loop's start as the loop refits every model's. What a loop that found the
    effect exactly would reach: the reference a diagnosis's after-error is measured against."""
    inject, _ = FAMILIES[family](np.random.default_rng(seed), size)  # synthetic's first draws
    test = specimen.tests[0]
    fit = fit_model(base, data[:1], (AppliedEffect(superstructure_scale(), {"scale": 1.0}),
                                     AppliedEffect(injected_effect(inject, family), {})),
                    {test[0]: declared_isolation(test, specimen.mass_t, specimen.slider_load_kN)}, max_evaluations=0)
    held, _ = heldout_errors(base, fit, data[1:], {d.test_id: dataclasses.replace(start[d.test_id], zeta=0.0)
                                                   for d in data[1:]})  # ζ held at 0, as the loop holds it
    return float(np.mean([np.mean(list(e.values())) for e in held.values()]))


def no_negative_probe(diagnosis) -> None:
    """No candidate of ``diagnosis`` is an optimiser failure or scored below zero."""
    for c in diagnosis.candidates:
        assert c.status != "optimiser failure", (c.name, c.score, c.reason)
        assert c.score is None or c.score >= 0, (c.name, c.score)


def named(diagnosis, family: str) -> bool:
    """The loop named ``family`` first, or said that its first effect is ambiguous with it (an
    ambiguity of a later effect does not count: the first is the effect the loop found)."""
    if not diagnosis.effects:
        return False
    first = diagnosis.effects[0].effect
    return first.family == family or any(a.names[0] == first.name and family in a.families
                                         for a in diagnosis.ambiguities)
