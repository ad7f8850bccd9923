"""The diagnosis core: one vocabulary and one round structure for release tests and device tests.

Vocabulary
----------
* an **effect** is a physical mechanism the base model lacks, of one :data:`FAMILIES` entry, with
  :class:`EffectParameter` s (unit, bounds, the *null* value at which the effect is the base
  model) and a *signature* (which channels, frequencies and phases of a record it shows in);
* a **fit** is a model (base + effects) fitted to the training records; its misfit is the sum of
  the channel-normalised squared errors (``sse``);
* a **probe** fits one candidate effect on top of the current fit, started from the current
  optimum with the effect at its null value, so that it cannot end worse than the current fit:
  its *score* is the fraction of the explainable training misfit (above the records' noise) it
  removes (≥ 0; a negative score is an optimiser failure, reported and never ranked);
* the **acceptance rule** (:class:`AcceptanceRule`) accepts a refitted candidate when the
  held-out error falls by a clear margin and an information criterion (BIC) falls too;
* a **candidate record** (:class:`CandidateRecord`) says what happened to a candidate in a round;
* **ambiguity**: accepted candidates of different families whose held-out errors are within the
  tie margin are reported together ("A or B", :class:`Ambiguity`) with what would separate them;
  so is an added effect whose form is also the mechanism of another family (its ``also``
  families, e.g. a second rubber group of another yield displacement is a gradual yield and an
  amplitude-dependent stiffness at once), or becomes one at its fitted values (a velocity law whose
  transition speed the records never reach is Coulomb friction plus a dashpot over them,
  :meth:`Problem.readings`): one form, two readings, that no fit can tell apart; and so is an
  added effect whose drops, training and held out, the refit keeps with the effect put back to its
  null value ("<family> or base": the base refinements it freed carry them).

Rounds (:func:`run_rounds`): probe every candidate (a probe whose effect's signature the residual
lacks is set aside) → refit the ``top_k`` leaders → accept on the
held-out error and the BIC, where the effect's own share of the held-out drop must reach the
rule's drop too (the refit with the effect put back to its null value: an effect refits the base's
shared parameters with it, and a drop they give the held-out tests without the effect acting
there is not the effect's) → add the best (of those within the tie margin of the lowest held-out
error, the one with the fewest fitted parameters: the records cannot prefer the larger model) →
polish it → repeat until none is accepted. A problem
(release tests, device tests) implements :class:`Problem`, the few operations the rounds need.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from hbis.errors import ConfigError, HbisError

__all__ = [
    "FAMILIES",
    "EffectParameter",
    "CandidateRecord",
    "AcceptanceRule",
    "Ambiguity",
    "Problem",
    "Rounds",
    "probe_score",
    "run_rounds",
    "separating_test",
    "split_tests",
]

#: Effect families: name → what the family is and where it shows (its signature).
FAMILIES: dict[str, str] = {
    "friction.velocity": "slider friction changing with slip speed: the force residual follows |v| within a "
                         "sliding phase, largest at low speed, near the stops",
    "friction.breakaway": "static friction above the sliding one: the slip starts late and the base stops early; "
                          "residual at the slip onset and at the stops",
    "friction.pressure": "friction changing with the contact pressure: the friction level differs between tests "
                         "or directions of different vertical load",
    "friction.backlash": "play in the linkage: no force over a dead zone after each reversal",
    "friction.presliding": "distributed slip before gross sliding (one-state Dahl/LuGre/Bouc-Wen laws): a rounded "
                           "force at reversals",
    "rubber.smooth_hysteresis": "rubber hysteresis with a gradual yield (Bouc-Wen, parallel elasto-plastic "
                                "groups): residual at the yield after each reversal, odd harmonics of the "
                                "isolation frequency",
    "rubber.viscoelastic": "rate-dependent rubber (Maxwell branches, creep and relaxation): a force in phase with "
                           "the velocity at the isolation frequency, a slow drift after the stop",
    "rubber.amplitude": "rubber stiffness changing with the amplitude or the history: the identified stiffness "
                        "differs between tests of different push, and within a test the secant stiffness "
                        "changes as the motion decays",
    "rubber.stiffening": "stiffening of the rubber at large strain: residual at the largest displacements",
    "structure.dof": "an additional structural DOF (slab, floor, roof appendage): a narrow-band residual in the "
                     "accelerations of its level at its own frequency, ringing after the stop",
    "structure.damping": "damping of the isolation or the structure not in the model (bearing viscosity): the "
                         "decay of every cycle, a force in phase with the velocity",
    "sensor.gain_lag": "a channel's gain and time lag: that channel alone, proportional to the response (gain) "
                       "or to its derivative (lag)",
    "sensor.offset": "a channel's offset: that channel alone, a constant over the whole record",
    "record.timing": "one time shift of every channel: the release onset placed off by a sample or more, or the "
                     "simulation's step at a low sampling rate; the same lag on several channels",
    "input.measured": "a model that reads a measured input channel (reported apart: it reads the force it should "
                      "predict)",
    "device.stiffness": "a spring in parallel with a device (centring or self-energising term): the force residual "
                        "is linear in the stroke, the same in both directions of motion",
}

#: What separates two families in a test (keys sorted alphabetically).
_SEPARATING: dict[tuple[str, str], str] = {
    ("friction.breakaway", "friction.velocity"): "a test at another push amplitude: breakaway acts at the slip "
                                                 "onset and the stops only, velocity friction over every sliding "
                                                 "phase in proportion to the slip speed",
    ("rubber.smooth_hysteresis", "rubber.viscoelastic"): "tests at two push amplitudes or speeds: hysteresis "
                                                         "depends on the displacement, viscoelasticity on the rate",
    ("rubber.viscoelastic", "structure.damping"): "a test of longer duration: Maxwell branches relax after the "
                                                  "stop, linear damping does not",
    ("rubber.amplitude", "rubber.viscoelastic"): "a release after a longer hold, or a record that lasts beyond the "
                                                 "relaxation time: a Maxwell branch relaxes with time, a stiffness "
                                                 "that remembers the rubber's history does not",
    ("record.timing", "sensor.gain_lag"): "the same test sampled at 1 kHz or more: a shift of the record's onset, "
                                          "and the error of a simulation step as long as the sampling interval, "
                                          "shrink with the interval; a sensor's own lag does not",
    ("friction.velocity", "structure.damping"): "a test with another peak velocity: viscous damping grows with "
                                                "speed without bound, velocity friction saturates",
    ("friction.backlash", "friction.presliding"): "a stroke with small reversals (smaller than the transition): "
                                                  "backlash keeps the force at zero over 2g after each one, "
                                                  "presliding rounds it from the first millimetre",
    ("friction.presliding", "friction.velocity"): "the same stroke at two rates: presliding depends on the distance "
                                                  "since reversal, velocity friction on the speed",
    ("rubber.amplitude", "rubber.smooth_hysteresis"): "cyclic tests at constant amplitudes: a stiffness that "
                                                      "depends on the amplitude changes each loop's secant "
                                                      "stiffness and keeps its shape, a gradual yield rounds the "
                                                      "corner of every loop after each reversal",
}


def separating_test(a: str, b: str) -> str:
    """What test would separate families ``a`` and ``b`` (from their signatures)."""
    key = tuple(sorted((a, b)))
    if "base" in key:  # the base model's refinements, which have no signature of their own
        return ("a test that measures what was refitted with the effect on its own (the base refinements it "
                "freed: for the superstructure's modes an ambient- or forced-vibration test), so that the effect "
                "must act alone")
    if key in _SEPARATING:
        return _SEPARATING[key]
    sa, sb = FAMILIES.get(a, a), FAMILIES.get(b, b)
    return f"a test where their signatures differ — {a}: {sa}; {b}: {sb}"


def split_tests(ids: Sequence[str], train: Sequence[str] | None, validate: Sequence[str] | None,
                default: Callable[[list[str]], tuple[list[str], list[str]]]) -> tuple[list[str], list[str]]:
    """Training and validation test ids of a dataset.

    Given both lists, they are used; given one, the other is the rest of the dataset; given
    neither, ``default(ids)`` chooses (each problem has its own rule). Unknown ids, a test in
    both lists and an empty training list are errors naming the flag.
    """
    ids = list(ids)
    for label, chosen in (("--train", train), ("--validate", validate)):
        unknown = [t for t in chosen or () if t not in ids]
        if unknown:
            raise ConfigError(f"{label}: unknown test id(s) {unknown}; the dataset has {ids}")
    if train is None and validate is None:
        train, validate = default(ids)
    elif train is None:
        train = [t for t in ids if t not in validate]
    elif validate is None:
        validate = [t for t in ids if t not in train]
    overlap = sorted(set(train) & set(validate))
    if overlap:
        raise ConfigError(f"tests {overlap} are both in --train and --validate")
    if not train:
        raise ConfigError("no training test left (give --train)")
    return list(train), list(validate)


@dataclass(frozen=True)
class EffectParameter:
    """One physical parameter of an effect.

    Attributes
    ----------
    name, unit, meaning : str
    lower, upper : float
        Search bounds (physical units), from the literature on bearings and sliders.
    null : float or None
        The value at which the effect is the base model (the probe's start), or None for a
        parameter that does not matter there (e.g. the transition speed of a friction law whose
        two levels are equal): the probe then starts it at the middle of its box (geometric
        middle for ``log``) and the probe's scan explores it.
    log : bool
        Search in log coordinates (ranges spanning decades).
    """

    name: str
    unit: str
    lower: float
    upper: float
    null: float | None
    meaning: str
    log: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper):
            raise ConfigError(f"effect parameter {self.name}: bounds [{self.lower}, {self.upper}] are not an interval")
        if self.null is not None and not self.lower <= self.null <= self.upper:
            raise ConfigError(f"effect parameter {self.name}: null value {self.null} outside "
                              f"[{self.lower}, {self.upper}]")
        if self.log and self.lower <= 0:
            raise ConfigError(f"effect parameter {self.name}: log search needs lower > 0, got {self.lower}")

    @property
    def start(self) -> float:
        """Start of a probe: the null value, else the middle of the box."""
        if self.null is not None:
            return self.null
        return math.sqrt(self.lower * self.upper) if self.log else 0.5 * (self.lower + self.upper)

    def as_dict(self, value: float | None = None) -> dict[str, Any]:
        out = {"unit": self.unit, "meaning": self.meaning, "lower": self.lower, "upper": self.upper,
               "null": self.null}
        if value is not None:
            out = {"value": float(value), **out}
        return out


#: Statuses of a candidate record.
STATUSES = ("accepted", "runner-up", "rejected", "not refitted", "optimiser failure", "signature absent")


@dataclass(frozen=True)
class CandidateRecord:
    """What the rounds did with one candidate in one round.

    Attributes
    ----------
    name, family : str
    round : int
    score : float or None
        Probe score (fraction of the training misfit removed; None when not probed).
    status : str
        One of :data:`STATUSES`.
    reason : str
        One sentence with the numbers behind the status.
    train_error, heldout_error : float or None
        Errors of the full refit [%] (mean channel NRMSE).
    delta_bic : float or None
        BIC of the refit minus the current model's.
    parameters : mapping
        The effect's parameter values (physical units) of the last fit.
    """

    name: str
    family: str
    round: int
    score: float | None
    status: str
    reason: str
    train_error: float | None = None
    heldout_error: float | None = None
    delta_bic: float | None = None
    parameters: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ConfigError(f"candidate {self.name}: status {self.status!r} is not one of {STATUSES}")

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "family": self.family, "round": self.round, "score": self.score,
                "status": self.status, "decision": f"{self.status}: {self.reason}", "train_error": self.train_error,
                "heldout_error": self.heldout_error, "delta_bic": self.delta_bic,
                "parameters": {k: float(v) for k, v in self.parameters.items()}}


@dataclass(frozen=True)
class AcceptanceRule:
    """When a refitted candidate is accepted.

    The held-out error must fall by at least ``max(min_drop_pp, min_drop_rel · before)`` [pp] and
    the BIC must fall (when there is no held-out data, the BIC alone decides). Accepted candidates
    of another family within ``tie_rel · before`` [pp] of the best held-out error are a tie.
    """

    min_drop_pp: float = 0.2
    min_drop_rel: float = 0.03
    tie_rel: float = 0.01

    def verdict(self, before: float | None, after: float | None, delta_bic: float) -> tuple[bool, str]:
        """(accepted, reason) of a candidate."""
        if before is None or after is None:
            return delta_bic < 0, f"ΔBIC {delta_bic:.1f} (no held-out data)"
        need = self.required_drop(before)
        ok = before - after >= need and delta_bic < 0
        return ok, f"held-out {before:.2f} → {after:.2f} % (needs a drop of {need:.2f}), ΔBIC {delta_bic:.1f}"

    def required_drop(self, before: float) -> float:
        """The held-out drop [pp] a candidate needs from an error of ``before`` [%]."""
        return max(self.min_drop_pp, self.min_drop_rel * before)

    def tie(self, before: float | None) -> float:
        """Held-out margin [pp] within which two accepted candidates cannot be told apart."""
        return self.tie_rel * (before or 0.0)


@dataclass(frozen=True)
class Ambiguity:
    """Two families the data do not separate.

    Attributes
    ----------
    names, families : tuple of str
        The chosen candidate first, then the runner-up (for one form read two ways: the added
        effect twice, its family and the other family its form is).
    margin_pp : float or None
        Their held-out errors' difference [pp]; None for one form.
    tie_pp : float or None
        The tie margin of the acceptance rule [pp]; None for one form.
    separating_test : str
    reason : str or None
        For one form: why it is the other family's mechanism too, when its fitted values make it
        so (None: the form always is).
    """

    names: tuple[str, str]
    families: tuple[str, str]
    margin_pp: float | None
    tie_pp: float | None
    separating_test: str
    reason: str | None = None

    def as_dict(self) -> dict[str, Any]:
        a, b = self.families
        if self.reason is not None:
            why = self.reason
        elif self.margin_pp is None:
            why = f"the form of {self.names[0]} is the mechanism of both (no fit can tell them apart)"
        else:
            why = f"held-out errors within {self.margin_pp:.2f} pp (tie margin {self.tie_pp:.2f} pp)"
        return {"names": list(self.names), "families": list(self.families), "margin_pp": self.margin_pp,
                "tie_pp": self.tie_pp, "separating_test": self.separating_test, "statement": f"{a} or {b}: {why}"}


def probe_score(sse_current: float, sse_probe: float, explainable: float | None = None,
                tol: float = 1e-9) -> tuple[float, bool]:
    """Score of a probe, ``(sse_current − sse_probe)/explainable``, and whether it is sound.

    ``explainable`` is the part of the current misfit above the records' noise (default: all
    of it), so that an effect confined to a quiet channel is not drowned by the noise of the
    others. A probe starts at the current optimum with the effect at its null value, so a sound
    optimiser cannot end above ``sse_current``: a score below ``−tol`` is an optimiser failure.
    """
    scale = sse_current if explainable is None else explainable
    if not (math.isfinite(sse_probe) and sse_current > 0 and scale > 0):
        return float("nan"), False
    score = (sse_current - sse_probe) / scale
    return score, score >= -tol


class Problem(Protocol):
    """The operations :func:`run_rounds` needs of a diagnosis problem (release or device tests).

    ``Fit`` is the problem's own fitted-model type; ``Effect`` its candidate type, with ``name``,
    ``family`` and ``also`` (the other families its form is the mechanism of, usually none).
    """

    def candidates(self, current: Any) -> Sequence[Any]:
        """Candidate effects not yet in ``current``."""

    def probe(self, current: Any, effect: Any) -> tuple[float, Any, Mapping[str, float]]:
        """(probe sse, probe fit or None, effect values) of ``effect`` on ``current`` (module notes)."""

    def sse(self, fit: Any) -> float:
        """Training misfit of a fit."""

    def explainable(self, fit: Any) -> float:
        """The part of a fit's misfit above the records' noise: the denominator of the probe
        scores (the misfit itself where the noise is not estimated)."""

    def signature(self, current: Any, effect: Any, values: Mapping[str, float]) -> str | None:
        """Why the residual of ``current`` lacks what ``effect`` at its probed ``values`` must
        show (a sentence with the numbers), or None when it shows it or nothing is checked. A
        candidate whose signature is absent is recorded and not ranked: its probe score came
        from absorbing a residual of another shape."""

    def refit(self, current: Any, effect: Any, values: Mapping[str, float], probe: Any) -> Any:
        """The full refit of ``current`` plus ``effect`` from the probe's values."""

    def heldout(self, fit: Any) -> float | None:
        """Mean held-out error of a fit [%], None without held-out data."""

    def heldout_without(self, fit: Any, effect: Any) -> float | None:
        """Mean held-out error [%] of ``fit`` with ``effect`` at its null value and everything else
        as fitted (None where the problem does not measure it)."""

    def train_error(self, fit: Any) -> float:
        """Mean training error of a fit [%]."""

    def train_without(self, fit: Any, effect: Any) -> float | None:
        """Mean training error [%] of ``fit`` with ``effect`` at its null value and everything else
        as fitted (None where the problem does not measure it)."""

    def delta_bic(self, current: Any, fit: Any) -> float:
        """BIC(fit) − BIC(current)."""

    def n_parameters(self, fit: Any) -> int:
        """Fitted parameters of a fit: of two accepted candidates within the tie margin, the one
        with fewer is chosen."""

    def polish(self, fit: Any) -> Any:
        """The accepted model refitted once more (small steps, local polish)."""

    def values(self, fit: Any) -> Mapping[str, float]:
        """The last added effect's parameter values of a fit."""

    def readings(self, fit: Any, effect: Any) -> Mapping[str, str]:
        """The other families whose mechanism ``effect`` becomes at its values in ``fit``
        (family → why, a sentence with the numbers), beyond its form's own ``also``."""


@dataclass(frozen=True)
class Rounds:
    """Result of :func:`run_rounds`.

    Attributes
    ----------
    final : Any
        The final fit.
    heldout : float or None
        Its held-out error [%].
    added : tuple
        The effects added, in order.
    records : tuple of CandidateRecord
    ambiguities : tuple of Ambiguity
        One per round where the chosen candidate's runner-up of another family tied.
    runner_up : tuple of (str, float) or ()
        Per round, the best rejected or tied alternative and its margin: held-out error [pp], or
        the BIC's when the problem has no held-out data.
    """

    final: Any
    heldout: float | None
    added: tuple
    records: tuple[CandidateRecord, ...]
    ambiguities: tuple[Ambiguity, ...]
    runner_up: tuple


def _in_order(fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
    return (fn(x) for x in items)


def _or_error(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)``, or the HbisError it raised: a fit that cannot be evaluated is a record."""
    try:
        return fn(*args)
    except HbisError as exc:
        return exc


def _own_share(problem: Problem, rule: AcceptanceRule, current: Any, fit: Any, effect: Any, before: float,
               after: float, without: float, why: str) -> tuple[bool, str, str | None]:
    """(accepted, reason, carried) of a candidate the rule accepts, once its own share of the held-out drop
    is measured: ``without``, the held-out error of its refit with the effect at its null value,
    less the refit's own, must reach the rule's drop from ``before``. Where it does not (the effect
    acts little or not at all on the held-out tests, which gain from the parameters refitted with
    it), the drop is still the effect's if the training tests, where it acts, fall by at least the
    same fraction: the shared parameters generalise better because the effect removed what biased
    them on the training tests, and a bias cannot cost more than the misfit it came from.
    ``carried`` says, for a candidate accepted so, when that training drop is not its own either:
    put back to its null value in the refit, the effect raises the training error by less than the
    rule's drop (an added DOF that ends inert while the modes it freed retune). It stays accepted
    (the modes moved because it was there to free them, and a true effect the optimiser has not
    yet placed looks the same) but its values are not what the records fix, and the diagnosis
    says so (:class:`Ambiguity` with the family ``base``)."""
    own, need = without - after, rule.required_drop(before)
    if own >= need:
        return True, why, None
    t0, t1 = problem.train_error(current), problem.train_error(fit)
    train_share, held_share = (t0 - t1) / t0, (before - after) / before
    where = (f"the refit with {effect.name} at its null value gives {without:.2f} % held out: the effect itself "
             f"lowers the held-out error by {own:.2f} pp (needs {need:.2f}); the training error, where it acts, "
             f"falls {t0:.2f} → {t1:.2f} % ({100 * train_share:.0f} % against the held-out {100 * held_share:.0f} %)")
    if train_share < held_share:
        return False, f"{why}; but {where}: the rest comes from what was refitted with it", None
    t_null, need_train = _or_error(problem.train_without, fit, effect), rule.required_drop(t0)
    if t_null is None or isinstance(t_null, HbisError) or t_null - t1 >= need_train:
        return True, f"{why}; {where}", None
    carried = (f"with {effect.name} at its null value the refit's training error is {t_null:.2f} % (the refit "
               f"{t1:.2f} %: the effect itself lowers it by {t_null - t1:.2f} pp, the rule's drop is "
               f"{need_train:.2f}) and its held-out error {without:.2f} % (the refit {after:.2f} %): "
               f"both drops come from what was refitted with it, and the records do not fix {effect.name}'s values")
    return True, f"{why}; {where}; but {carried}", carried


def run_rounds(problem: Problem, base: Any, *, rule: AcceptanceRule = AcceptanceRule(), top_k: int = 2,
               min_score: float = 0.02, max_rounds: int = 3,
               progress: Callable[[str], None] | None = None,
               map_fits: Callable[[Callable[[Any], Any], Sequence[Any]], Iterator[Any]] = _in_order) -> Rounds:
    """The rounds of the module notes on ``problem``, from the fitted base model ``base``.

    ``map_fits(fn, items)`` yields ``fn(item)`` of every item in order. The probes of a round are
    independent fits, and so are the refits of its leaders with their held-out errors: a problem
    may run them side by side (:func:`hbis.loop.forkmap.fork_map`); the results must not depend
    on how."""
    say = progress or (lambda text: None)
    current, held = base, problem.heldout(base)
    records: list[CandidateRecord] = []
    added, ambiguities, runners = [], [], []
    carried: dict[str, dict[str, str]] = {}  # added effect → {"base": why its drops are not its own}

    def probe_one(item):
        return _or_error(problem.probe, *item)

    def refit_one(item):
        """(refit, its held-out error, its ΔBIC, its held-out error with the effect at its null value
        where the rule accepts it, else None), or the HbisError that stopped it."""
        cand = _or_error(problem.refit, *item)
        if isinstance(cand, HbisError):
            return cand
        after = _or_error(problem.heldout, cand)
        if isinstance(after, HbisError):
            return after
        dbic = problem.delta_bic(item[0], cand)
        ok, _ = rule.verdict(held, after, dbic)
        without = _or_error(problem.heldout_without, cand, item[1]) if ok and held is not None else None
        return cand, after, dbic, None if isinstance(without, HbisError) else without

    for rnd in range(1, max_rounds + 1):
        total = problem.sse(current)
        explainable = problem.explainable(current)
        probes = []
        candidates = list(problem.candidates(current))
        for e, outcome in zip(candidates, map_fits(probe_one, [(current, e) for e in candidates])):
            say(f"round {rnd}: probe {e.name}")
            if isinstance(outcome, HbisError):
                records.append(CandidateRecord(e.name, e.family, rnd, None, "optimiser failure",
                                               f"the probe could not be evaluated: {outcome}"))
                continue
            sse, probe, values = outcome
            score, sound = probe_score(total, sse, explainable)
            if not sound:
                records.append(CandidateRecord(e.name, e.family, rnd, score, "optimiser failure",
                                               f"the probe ended above the model it started from "
                                               f"(score {score:.3g}): not ranked", parameters=values))
                continue
            absent = problem.signature(current, e, values)
            if absent:
                records.append(CandidateRecord(e.name, e.family, rnd, score, "signature absent", absent,
                                               parameters=values))
                continue
            probes.append((max(score, 0.0), e, values, probe))
        probes.sort(key=lambda p: -p[0])
        leaders = [p for p in probes[:top_k] if p[0] >= min_score]  # a prefix: sorted by score
        tasks = [(current, e, values, fit) for _, e, values, fit in leaders]
        accepted = []
        for (score, e, values, _), outcome in zip(leaders, map_fits(refit_one, tasks)):
            say(f"round {rnd}: refit {e.name}")
            if isinstance(outcome, HbisError):
                records.append(CandidateRecord(e.name, e.family, rnd, score, "optimiser failure",
                                               f"the refit could not be evaluated: {outcome}", parameters=values))
                continue
            cand, after, dbic, without = outcome
            ok, why = rule.verdict(held, after, dbic)
            note = None
            if ok and without is not None:
                ok, why, note = _own_share(problem, rule, current, cand, e, held, after, without, why)
            records.append(CandidateRecord(e.name, e.family, rnd, score, "accepted" if ok else "rejected", why,
                                           problem.train_error(cand), after, dbic, problem.values(cand)))
            if ok:
                accepted.append((after if after is not None else dbic, cand, e, len(records) - 1, note))
        for score, e, values, _ in probes[len(leaders):]:
            records.append(CandidateRecord(e.name, e.family, rnd, score, "not refitted",
                                           f"probe score {score:.3f} (refits the {top_k} best above "
                                           f"{min_score})", parameters=values))
        if not accepted:
            break
        accepted.sort(key=lambda a: a[0])
        tie = rule.tie(held)
        if held is not None:  # within the noise of the held-out error the simpler model is chosen
            tied = [a for a in accepted if a[0] - accepted[0][0] <= tie]
            simplest = min(tied, key=lambda a: (problem.n_parameters(a[1]), a[0]))
            accepted.remove(simplest)
            accepted.insert(0, simplest)
        key, chosen, effect, _, note = accepted[0]
        if note:
            carried[effect.name] = {"base": note}
        unit = "pp" if held is not None else "in BIC"  # without held-out data the BIC ranks
        for other_key, other_fit, other, idx, _ in accepted[1:]:
            rec = records[idx]
            margin = float(other_key - key)
            where = (f"{margin:.2f} {unit} behind {effect.name}" if margin >= 0 else
                     f"{-margin:.2f} {unit} ahead of {effect.name}, within the tie margin {tie:.2f} pp, with "
                     f"{problem.n_parameters(other_fit)} parameters against {problem.n_parameters(chosen)}")
            records[idx] = CandidateRecord(rec.name, rec.family, rec.round, rec.score, "runner-up",
                                           f"accepted, {where}: " + rec.reason,
                                           rec.train_error, rec.heldout_error, rec.delta_bic, rec.parameters)
        if len(accepted) > 1:
            other_key, _, other, _, _ = accepted[1]
            margin = abs(float(other_key - key))
            runners.append((other.name, margin))
            if held is not None and other.family != effect.family and margin <= tie:
                ambiguities.append(Ambiguity((effect.name, other.name), (effect.family, other.family), margin, tie,
                                             separating_test(effect.family, other.family)))
        say(f"round {rnd}: polish {effect.name}")
        current = problem.polish(chosen)
        held = problem.heldout(current)
        added.append(effect)
    for effect in added:  # its form's readings, those of its values in the final model, the base's
        for family, why in {**dict.fromkeys(effect.also), **problem.readings(current, effect),
                            **carried.get(effect.name, {})}.items():
            ambiguities.append(Ambiguity((effect.name, effect.name), (effect.family, family), None, None,
                                         separating_test(effect.family, family), why))
    return Rounds(current, held, tuple(added), tuple(records), tuple(ambiguities), tuple(runners))
