"""Earthquake response study of an isolated building under a set of records (thesis §4.8.2–4.8.3).

Every record (scaled or as recorded) is applied as a ground acceleration, P = −M·1·ü_g, to
the building starting at rest and undeformed; the run continues ``tail_s`` seconds after
the record so that the peak of the free vibration and the residual displacement are seen.
Per record the study reports what Figs 4.15–4.20 show: the peak absolute acceleration of
every level (0 = base slab), the peak base displacement relative to the ground and the
bearing shear strain γ_max = u_b/t_r, the peak inter-story drift of every story
(story k between levels k−1 and k, drift = Δu/h_k), the residual base displacement at the
end of the run, and the energy balance error of the run (Eq 4.37).  The set's mean of the
peaks is compared with the code displacement demand of Eq 4.41.

Histories of one bearing and one slider are shares of their lumped groups: bearings of a
group share the yield displacement and k1/k0, so each carries k0_i/Σk0 of the group force
(and k0_i/Σk0 of the stiffening springs on its DOF: the bearings' own large-strain stiffening);
sliders of one DOF share the slip, and each is given μ_i N_i / Σ μN of the group force (exact
while sliding; an assumption while stuck, when the split is statically indeterminate).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from hbis import engine
from hbis.earthquake.scaling import ScalingResult
from hbis.model.loads import GroundAcceleration
from hbis.errors import ConfigError
from hbis.io.ground_motion import GroundMotionRecord
from hbis.io.units import G

__all__ = ["RecordResponse", "RecordHistories", "StudyResult", "histories", "run_record", "run_study", "summarise"]

#: NTC08 serviceability drift limit of the thesis: 2/3 · 0.5 % (Fig 4.17).
DRIFT_LIMIT = 2.0 / 3.0 * 0.005


@dataclass(frozen=True)
class RecordResponse:
    """Peak demands of one record run.

    Attributes
    ----------
    name : str
        Record name.
    scale : float
        Factor applied to the record (dimensionless).
    pga_g : float
        Peak ground acceleration of the applied (scaled) record, g.
    peak_base_displacement_m : float
        max |u_b| relative to the ground, m.
    peak_floor_acceleration_g : tuple of float
        max |absolute acceleration| of levels 0 (base slab) … N, g.
    peak_drift : tuple of float
        max |u_k − u_{k−1}|/h_k of stories 1 … N (fraction; 0.0033 = 0.33 %).
    gamma_max : float
        Bearing shear strain peak_base_displacement / t_r (dimensionless; 1.0 = 100 %).
    residual_m : float
        Base displacement at the end of the run, m.
    energy_balance_error : float
        Relative energy balance error of the run (Eq 4.37; fraction of the input energy).
    solver : str
        Backend that solved the steps.
    """

    name: str
    scale: float
    pga_g: float
    peak_base_displacement_m: float
    peak_floor_acceleration_g: tuple[float, ...]
    peak_drift: tuple[float, ...]
    gamma_max: float
    residual_m: float
    energy_balance_error: float
    solver: str

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready mapping."""
        return asdict(self)


@dataclass(frozen=True)
class RecordHistories:
    """Time histories of one record run, for the figures (SI units, kN).

    Attributes
    ----------
    name : str
        Record name.
    time : ndarray (nt,)
        Time from the start of the record, s.
    ground_acc : ndarray (nt,)
        Applied ground acceleration, m/s².
    a_abs, u : ndarray (nt, N+1)
        Absolute accelerations (m/s²) and displacements relative to the ground (m), base first.
    drift : ndarray (nt, N)
        Inter-story drifts (fraction).
    bearing_u, bearing_force : ndarray (nt,)
        Deformation (m) and force (kN) of one rubber bearing.
    slider_u, slider_force : ndarray (nt,)
        Slip (m) and friction force (kN) of one slider.
    plastic : ndarray (nt,) of bool
        The bearing's plastic slider is yielding.
    energy : mapping name -> ndarray (nt,)
        E_K, E_S (superstructure + rubber), E_D^RB, E_D^SB, E_VD, E_I (kN·m).
    """

    name: str
    time: np.ndarray
    ground_acc: np.ndarray
    a_abs: np.ndarray
    u: np.ndarray
    drift: np.ndarray
    bearing_u: np.ndarray
    bearing_force: np.ndarray
    slider_u: np.ndarray
    slider_force: np.ndarray
    plastic: np.ndarray
    energy: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class StudyResult:
    """The response study of a record set.

    Attributes
    ----------
    records : tuple of RecordResponse
        Peak demands of each record (units in their field docs).
    mean : mapping
        Mean over the records of peak_base_displacement_m (m), peak_floor_acceleration_g (g),
        peak_drift (fraction), gamma_max (dimensionless) and |residual_m| (m).
    code_demand_m : float or None
        Code displacement demand d(T_is, ζ) (Eq 4.41), if a code spectrum was given.
    T_is, zeta_is : float or None
        Isolation period (s) and damping (fraction) of the demand.
    story_heights_m : tuple of float
        Story heights h_1 … h_N of the drifts, m.
    drift_limit : float
        Drift limit shown and reported (fraction; 0.0033 = 0.33 %).
    rubber_thickness_m : float
        Total rubber thickness t_r of a bearing, m.
    scaling : ScalingResult or None
        The scaling check of the records (factors dimensionless, periods s).
    histories : tuple of RecordHistories
        Histories of every run, if they were kept (for the figures).
    """

    records: tuple[RecordResponse, ...]
    mean: Mapping[str, Any]
    code_demand_m: float | None
    T_is: float | None
    zeta_is: float | None
    story_heights_m: tuple[float, ...]
    drift_limit: float
    rubber_thickness_m: float
    scaling: ScalingResult | None = field(default=None, repr=False)
    histories: tuple[RecordHistories, ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready mapping (the scaling check as its rule, factors and minimum ratio)."""
        out: dict[str, Any] = {
            "records": [r.to_dict() for r in self.records],
            "mean": dict(self.mean),
            "code_demand_m": self.code_demand_m,
            "T_is_s": self.T_is,
            "zeta_is": self.zeta_is,
            "story_heights_m": list(self.story_heights_m),
            "drift_limit": self.drift_limit,
            "rubber_thickness_m": self.rubber_thickness_m,
        }
        if self.scaling is not None:
            out["scaling"] = {
                "rule": self.scaling.rule,
                "factors": self.scaling.factors.tolist(),
                "period_range_s": [float(self.scaling.periods[0]), float(self.scaling.periods[-1])],
                "min_mean_to_code_ratio": self.scaling.min_ratio,
                "critical_period_s": self.scaling.critical_period,
            }
        return out


def _story_drifts(u: np.ndarray, story_heights_m: Sequence[float]) -> np.ndarray:
    heights = np.asarray(story_heights_m, dtype=float)
    if heights.size != u.shape[1] - 1:
        raise ConfigError(
            f"story heights: {heights.size} given, the model has {u.shape[1] - 1} floors"
        )
    if np.any(~np.isfinite(heights)) or np.any(heights <= 0):
        raise ConfigError(f"story heights must be > 0 m, got {heights.tolist()}")
    return np.diff(u, axis=1) / heights[None, :]


def summarise(
    result,
    record: GroundMotionRecord,
    scale: float,
    story_heights_m: Sequence[float],
    rubber_thickness_m: float,
) -> RecordResponse:
    """Peak demands of one simulation result (a :class:`hbis.engine.SimulationResult`)."""
    if not (np.isfinite(rubber_thickness_m) and rubber_thickness_m > 0):
        raise ConfigError(f"rubber thickness t_r must be > 0 m, got {rubber_thickness_m!r}")
    u = np.asarray(result.u)
    drift = _story_drifts(u, story_heights_m)
    peak_ub = float(np.max(np.abs(u[:, 0])))
    return RecordResponse(
        name=record.name,
        scale=float(scale),
        pga_g=float(scale) * record.pga_g,
        peak_base_displacement_m=peak_ub,
        peak_floor_acceleration_g=tuple(float(x) for x in np.max(np.abs(result.a_abs), axis=0) / G),
        peak_drift=tuple(float(x) for x in np.max(np.abs(drift), axis=0)),
        gamma_max=peak_ub / rubber_thickness_m,
        residual_m=float(u[-1, 0]),
        energy_balance_error=float(result.energy_balance_error),
        solver=str(result.solver),
    )


def histories(result, building, record_name: str, story_heights_m: Sequence[float],
              bearing: int = 0, slider: int | None = None) -> RecordHistories:
    """Time histories of a run for the figures.

    Parameters
    ----------
    result : hbis.engine.SimulationResult
    building : hbis.model.Building
        The simulated building (its bearings and sliders pick the device shown).
    record_name : str
    story_heights_m : sequence of float
    bearing : int
        Index into ``building.bearings`` of the bearing shown.
    slider : int, optional
        Index into ``building.sliders``; default the most heavily loaded slider (the thesis
        shows a type-2 slider, V = 900 kN).
    """
    asm = building.assemble()
    u = np.asarray(result.u)
    b = building.bearings[bearing]
    group = _rubber_group(asm.rubber, b)
    bearing_force = result.F_e[:, group] * (b.k0 / asm.rubber.k_e[group])
    if asm.springs.size:  # the bearings' own stiffening, shared like their elastic stiffness
        on_dof = asm.rubber.B[b.dof] > 0
        bearing_force = bearing_force + asm.spring_forces(u)[:, b.dof] * (b.k0 / asm.rubber.k_e[on_dof].sum())
    plastic = np.abs(result.F_p[:, group]) >= asm.rubber.F_y[group] * (1.0 - 1e-9)
    if slider is None:
        slider = int(np.argmax([s.axial_load_kN for s in building.sliders]))
    s = building.sliders[slider]
    fgroup = int(np.flatnonzero(asm.friction.B[s.dof])[0])
    share = s.mu * s.axial_load_kN / asm.friction.F_f0[fgroup] if asm.friction.F_f0[fgroup] > 0 else 0.0
    e = result.energy
    energy = {
        "E_K": e.kinetic,
        "E_S": e.strain_superstructure + e.strain_rubber,
        "E_D^RB": e.plastic_rubber,
        "E_D^SB": e.friction,
        "E_VD": e.viscous,
        "E_I": e.input,
    }
    return RecordHistories(
        name=record_name,
        time=np.asarray(result.time),
        ground_acc=np.asarray(result.a_abs[:, 0] - result.a[:, 0]),
        a_abs=np.asarray(result.a_abs),
        u=u,
        drift=_story_drifts(u, story_heights_m),
        bearing_u=u[:, b.dof],
        bearing_force=bearing_force,
        slider_u=u[:, s.dof],
        slider_force=result.F_f[:, fgroup] * share,
        plastic=plastic,
        energy=energy,
    )


def _rubber_group(rubber, bearing) -> int:
    """Index of the lumped rubber group that holds ``bearing`` (same DOF, u_y and k1/k0)."""
    u_y = rubber.F_y / rubber.k_e
    ratio = rubber.k_h / rubber.k_e
    target_ratio = bearing.k1 / (bearing.k0 - bearing.k1)
    match = np.flatnonzero(
        (rubber.B[bearing.dof] == 1.0)
        & np.isclose(u_y, bearing.u_y, rtol=1e-9, atol=0.0)
        & np.isclose(ratio, target_ratio, rtol=1e-9, atol=0.0)
    )
    if match.size != 1:
        raise ConfigError(f"cannot find the lumped rubber group of bearing {bearing!r}")
    return int(match[0])


def run_record(
    config,
    record: GroundMotionRecord,
    *,
    scale: float = 1.0,
    solver: str | None = None,
    dt: float | None = None,
    tail_s: float = 10.0,
):
    """Simulate the building of ``config`` under one record, from rest.

    Parameters
    ----------
    config : hbis.Config
        Model configuration (its own load is replaced by the record).
    record : GroundMotionRecord
    scale : float
        Factor applied to the record.
    solver : str, optional
        Engine backend; default the config's.
    dt : float, optional
        Simulation time step (s); default the config's (the record is interpolated
        linearly onto the simulation grid).
    tail_s : float
        Free vibration simulated after the end of the record (s).

    Returns
    -------
    hbis.engine.SimulationResult
    """
    if not (np.isfinite(tail_s) and tail_s >= 0):
        raise ConfigError(f"tail_s must be >= 0 s, got {tail_s!r}")
    load = GroundAcceleration(record.dt, record.acc, scale=float(scale))
    return engine.simulate(config, load, solver=solver, dt=dt, duration=record.duration + tail_s)


def run_study(
    config,
    records: Sequence[GroundMotionRecord],
    *,
    scales: Sequence[float] | None = None,
    story_heights_m: Sequence[float] | None = None,
    rubber_thickness_m: float = 0.15,
    drift_limit: float = DRIFT_LIMIT,
    code_demand_m: float | None = None,
    T_is: float | None = None,
    zeta_is: float | None = None,
    scaling: ScalingResult | None = None,
    solver: str | None = None,
    dt: float | None = None,
    tail_s: float = 10.0,
    keep_histories: bool = False,
    progress: bool | None = False,
):
    """Run every record and collect the peak demands and their mean.

    Parameters
    ----------
    config : hbis.Config
    records : sequence of GroundMotionRecord
    scales : sequence of float, optional
        Factor of each record (default 1, as recorded; or ``scaling.factors``).
    story_heights_m : sequence of float, optional
        Story heights h_1 … h_N (m), bottom first; default ``config.story_heights_m``.
    rubber_thickness_m : float
        Total rubber thickness t_r of a bearing (m) for γ = u_b/t_r.
    drift_limit : float
        Drift limit shown and reported (fraction).
    code_demand_m, T_is, zeta_is : float, optional
        Code displacement demand (Eq 4.41) and the isolation properties it was taken at.
    scaling : ScalingResult, optional
        The scaling check, reported with the study.
    solver, dt, tail_s
        As in :func:`run_record`.
    keep_histories : bool
        Keep the histories of every run in ``StudyResult.histories`` (for the figures).
    progress : bool or None
        Progress bar over the records on stderr (tqdm), shown once the study has run 2 s;
        None: only when stderr is a terminal; False (default): never.

    Returns
    -------
    StudyResult
    """
    if not records:
        raise ConfigError("the record set is empty")
    if scales is None:
        scales = scaling.factors if scaling is not None else np.ones(len(records))
    if len(scales) != len(records):
        raise ConfigError(f"{len(scales)} scale factors for {len(records)} records")
    if story_heights_m is None:
        story_heights_m = config.story_heights_m
    if not story_heights_m:
        raise ConfigError("story heights are needed for the drifts: give them or set [model] story_heights_m")
    from tqdm.auto import tqdm

    responses, kept = [], []
    for record, scale in tqdm(list(zip(records, scales)), desc="earthquake", unit="record", leave=False, delay=2.0,
                              disable=None if progress is None else not progress):
        result = run_record(config, record, scale=scale, solver=solver, dt=dt, tail_s=tail_s)
        responses.append(summarise(result, record, scale, story_heights_m, rubber_thickness_m))
        if keep_histories:
            kept.append(histories(result, config.building, record.name, story_heights_m))
    mean = {
        "peak_base_displacement_m": float(np.mean([r.peak_base_displacement_m for r in responses])),
        "peak_floor_acceleration_g": np.mean([r.peak_floor_acceleration_g for r in responses], axis=0).tolist(),
        "peak_drift": np.mean([r.peak_drift for r in responses], axis=0).tolist(),
        "gamma_max": float(np.mean([r.gamma_max for r in responses])),
        "residual_m": float(np.mean([abs(r.residual_m) for r in responses])),
    }
    return StudyResult(
        tuple(responses), mean, code_demand_m, T_is, zeta_is, tuple(float(h) for h in story_heights_m),
        float(drift_limit), float(rubber_thickness_m), scaling, tuple(kept),
    )
