"""The identification pipeline of one release test: stage 1 → stage 2 → synthesis (→ one stage).

:func:`identify_building` is the one place that chains the stages (Sec 3.4, 3.5, 4.7.1); the
command line (``hbis identify --stage synthesis|full``) and the loop (:mod:`hbis.loop`) both
call it:

1. stage 1 (:func:`~hbis.identify.stage1.identify_isolation`): the isolation on the rigid
   superstructure, the mass from the push force;
2. stage 2 (:func:`~hbis.identify.stage2.identify_superstructure`): the fixed-base
   superstructure from the relative floor response, searched in :func:`superstructure_search`;
3. synthesis (:func:`~hbis.identify.synthesis.synthesize`): the full building, its
   superstructure mass scale λ calibrated on the floors;
4. refinement (:func:`~hbis.identify.synthesis.refine_isolation`, optional): stage 1 again on
   the flexible model at λ, then λ again;
5. one stage (:func:`~hbis.identify.full.identify_full`, optional): every parameter at once
   from the two-stage result.

What a stage pins to a bound of its search, or refuses, is kept as a :class:`Finding` (what,
where, by how much): on data with an effect the model lacks, the stages distort (masses,
modes, λ, bounds), and those distortions point at the effect. A refinement that fails leaves
the rigid synthesis in place with a finding; the stages that have no fallback raise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hbis.errors import ConfigError, HbisError
from hbis.identify.datasets import ProcessedRecord, SuperstructureData, isolation_data, superstructure_data
from hbis.identify.full import (FullIdentification, WARM_STEP, full_space, identify_full,
                                start_from_stages)
from hbis.identify.stage1 import IsolationIdentification, identify_isolation
from hbis.identify.stage2 import (SuperstructureIdentification, identify_superstructure, parameter_names,
                                  spectral_periods, superstructure_space, superstructure_table)
from hbis.identify.synthesis import Synthesis, refine_isolation, synthesize

__all__ = ["Finding", "BuildingIdentification", "superstructure_search", "identify_building"]


@dataclass(frozen=True)
class Finding:
    """Something a stage could not fit as the model assumes.

    Attributes
    ----------
    stage : str
        ``"isolation"``, ``"superstructure"``, ``"synthesis"`` or ``"refinement"``; ``"records"``
        for a device-test record outside the model (:func:`hbis.loop.diagnose.record_findings`);
        ``"split"`` for a release-test diagnosis without a held-out test; ``"loop"`` for an added
        effect's parameter a release-test diagnosis pinned to a bound of the library's range
        (:func:`hbis.loop.release.diagnose.bound_findings`) or an added stiffening whose onset
        shape the training tests do not fix (:func:`hbis.loop.release.diagnose.shape_finding`).
    what : str
        The parameter or check concerned (e.g. ``"zeta"``, ``"lambda"``, ``"T3"``).
    detail : str
        One sentence with the numbers (the bound reached, the error raised).
    """

    stage: str
    what: str
    detail: str

    def as_dict(self) -> dict[str, str]:
        return {"stage": self.stage, "what": self.what, "detail": self.detail}


@dataclass(frozen=True)
class BuildingIdentification:
    """Result of :func:`identify_building` for one test.

    Attributes
    ----------
    The stage results (isolation, superstructure, synthesis, one stage) give their parameters'
    units in their own docs: masses t, stiffnesses kN/m, forces kN, periods s, ratios as fractions.

    test_id : str
        Test identifier.
    isolation : IsolationIdentification
        Stage 1 on the rigid superstructure.
    superstructure : SuperstructureIdentification
        Stage 2.
    rigid_synthesis : Synthesis
        The synthesis with the rigid stage 1 (before the refinement).
    isolation_refined : IsolationIdentification or None
        Stage 1 refined on the flexible model (None without refinement, or when it failed).
    synthesis : Synthesis
        The final two-stage model (refined when ``isolation_refined`` is not None).
    one_stage : FullIdentification or None
        The joint fit from the two-stage result, when asked for.
    findings : tuple of Finding
        What the stages pinned to a bound or refused (text; the numbers carry their units).
    """

    test_id: str
    isolation: IsolationIdentification
    superstructure: SuperstructureIdentification
    rigid_synthesis: Synthesis
    isolation_refined: IsolationIdentification | None
    synthesis: Synthesis
    one_stage: FullIdentification | None
    findings: tuple[Finding, ...]

    @property
    def isolation_final(self) -> IsolationIdentification:
        """The stage-1 result the final synthesis is built on."""
        return self.isolation_refined if self.isolation_refined is not None else self.isolation


def superstructure_search(n_floors: int, x0: Mapping[str, float] | None = None,
                          lower: Mapping[str, float] | None = None,
                          upper: Mapping[str, float] | None = None, *,
                          data: SuperstructureData | None = None) -> tuple[Any, float]:
    """Stage 2's default search: :func:`~hbis.identify.stage2.superstructure_table` (Table 3.5
    for 3 floors) with the total superstructure mass held (no ``m_s``), updated by
    ``x0``/``lower``/``upper`` (names of :func:`~hbis.identify.stage2.parameter_names`). On a
    building without the table the periods start from ``data``'s spectrum
    (:func:`~hbis.identify.stage2.spectral_periods`), as the table's were read off Augusta's.

    Returns the :class:`~hbis.identify.cmaes.ParameterSpace` and the total mass [t] of the
    start, which the mass penalty of Eq 3.18 holds.
    """
    names = parameter_names(n_floors)
    periods = None if data is None else spectral_periods(data.base_acc, data.rel_acc, data.dt, n_floors)
    table = {k: {n: v for n, v in d.items() if n != "m_s"} for k, d in superstructure_table(n_floors, periods).items()}
    given = {"x0": dict(x0 or {}), "lower": dict(lower or {}), "upper": dict(upper or {})}
    for label, mapping in given.items():
        unknown = sorted(set(mapping) - set(names))
        if unknown:
            raise ConfigError(f"stage 2 {label}: unknown parameter(s) {unknown}; known: {list(names)}")
    merged = {k: {**table[k], **given[k]} for k in table}
    space = superstructure_space(merged["x0"], merged["lower"], merged["upper"])
    total = sum(v for k, v in merged["x0"].items() if k.startswith("m"))
    return space, total


def _bound_findings(stage: str, hits: Mapping[str, str], space) -> list[Finding]:
    """A finding per parameter that ended on a bound of ``space`` (``{name: "lower"|"upper"}``)."""
    out = []
    for name, side in hits.items():
        i = space.index(name)
        bound = space.lower[i] if side == "lower" else space.upper[i]
        out.append(Finding(stage, name, f"{name} ended on its {side} bound ({bound:.4g})"))
    return out


def identify_building(
    record: ProcessedRecord,
    *,
    isolation_runs: int = 10,
    superstructure_runs: int = 6,
    refine: bool = True,
    one_stage_runs: int = 0,
    seed: int = 1,
    scheduler: Any = "local",
    ramp_s: float = 0.02,
    mass_t: float | None = None,
    isolation_search: Mapping[str, Mapping[str, float]] | None = None,
    superstructure_overrides: Mapping[str, Mapping[str, float]] | None = None,
    superstructure_model=None,
    checkpoint: Any = None,
    progress: bool | None = None,
) -> BuildingIdentification:
    """Identify the full building from one processed release test (module notes).

    Parameters
    ----------
    record : ProcessedRecord
        One processed release test (:func:`~hbis.identify.datasets.load_processed`).
    isolation_runs, superstructure_runs : int
        IPOP-CMA-ES runs of stage 1 and stage 2.
    refine : bool
        Refine stage 1 on the flexible model at λ (step 4).
    one_stage_runs : int
        Runs of the joint fit from the two-stage result (0: none).
    seed : int
    scheduler
        Dask scheduler of every stage (``"local"``, ``"processes"``, an address, or None for
        serial), as :func:`hbis.identify.cmaes.minimize` takes it.
    ramp_s : float
        Release ramp of the push load [s].
    mass_t : float, optional
        A known building mass [t] (else the push force fixes it).
    isolation_search : mapping, optional
        ``{"x0": …, "lower": …, "upper": …}`` of stage 1 (physical names, mu and zeta as ratios).
    superstructure_overrides : mapping, optional
        The same for stage 2, on top of :func:`superstructure_search`.
    superstructure_model : Superstructure, optional
        Declared floors per unit building mass: stage 1 on the flexible model instead of the rigid one.
    checkpoint : callable, optional
        ``checkpoint(stage) -> path or None``: checkpoint file of each stage's search.
    progress : bool, optional
        Progress bars of the searches.

    Returns
    -------
    BuildingIdentification
    """
    search = {k: dict((isolation_search or {}).get(k, {})) for k in ("x0", "lower", "upper")}
    over = {k: dict((superstructure_overrides or {}).get(k, {})) for k in ("x0", "lower", "upper")}
    ckpt = checkpoint or (lambda stage: None)
    d = isolation_data(record)
    s = superstructure_data(record)
    findings: list[Finding] = []

    r1 = identify_isolation(d.disp, d.vel, d.dt, d.u0, push_force_kN=d.push_force_kN, mass_t=mass_t,
                            x0=search["x0"], lower=search["lower"], upper=search["upper"], ramp_s=ramp_s,
                            runs=isolation_runs, seed=seed, scheduler=scheduler, checkpoint=ckpt("isolation"),
                            progress=progress, superstructure=superstructure_model)
    findings += [Finding("isolation", name, f"{name} ended on its {side} bound of the stage-1 search")
                 for name, side in r1.on_bound.items()]

    space, total = superstructure_search(s.rel_vel.shape[0], **over, data=s)
    r2 = identify_superstructure(s.base_acc, s.rel_vel, s.rel_acc, s.dt, space, rel_disp=s.rel_disp,
                                 total_mass=total, runs=superstructure_runs, seed=seed, scheduler=scheduler,
                                 checkpoint=ckpt("superstructure"), progress=progress)
    findings += _bound_findings("superstructure", r2.identification.bound_hits, r2.identification.space)
    if not r2.periods_decreasing:
        findings.append(Finding("superstructure", "periods", "the identified periods do not decrease"))
    if not r2.node_pattern_ok:
        findings.append(Finding("superstructure", "modes", "the mode shapes do not have the expected node pattern"))

    rigid = synthesize(r1.parameters, r2.model, disp=d.disp, vel=d.vel, acc=d.acc, dt=d.dt, u0=d.u0, ramp_s=ramp_s)
    refined, syn = None, rigid
    if refine:
        try:
            refined = refine_isolation(r1.parameters, r2.model, rigid.lam, disp=d.disp, vel=d.vel, dt=d.dt,
                                       u0=d.u0, push_force_kN=d.push_force_kN, ramp_s=ramp_s, seed=seed,
                                       scheduler=scheduler)
            syn = synthesize(refined.parameters, r2.model, disp=d.disp, vel=d.vel, acc=d.acc, dt=d.dt, u0=d.u0,
                             ramp_s=ramp_s)
        except HbisError as exc:
            refined, syn = None, rigid
            findings.append(Finding("refinement", "isolation", f"the flexible refit failed ({exc}); the rigid "
                                    "stage 1 is kept"))
    if syn.lambda_on_bound is not None:
        findings.append(Finding("synthesis", "lambda", f"λ = {syn.lam:.4g} ended on its {syn.lambda_on_bound} "
                                "bound: stage 1's mass and stage 2's floors do not fit one building"))

    one = None
    if one_stage_runs > 0:
        iso = refined.parameters if refined is not None else r1.parameters
        m = iso.m or float(syn.base_mass + syn.superstructure_mass)
        start = start_from_stages(iso.ratios, syn.building.superstructure.masses, r2.model.periods,
                                  r2.model.damping, r2.model.modes[:, 0], m)
        one = identify_full(d, s, space=full_space(r2.model.n_floors, start=start, step=WARM_STEP),
                            runs=one_stage_runs, seed=seed, ramp_s=ramp_s, scheduler=scheduler, progress=progress)
    return BuildingIdentification(record.test_id, r1, r2, rigid, refined, syn, one, tuple(findings))
