"""The diagnosis core's rounds on a problem made by hand: a probe that ends above the model it
started from is an optimiser failure and is never refitted; the best accepted candidate is added;
a tie with another family is reported as ambiguous, a clear margin as a runner-up, and of tied
candidates the one with fewer parameters is added; a candidate
whose signature the residual lacks is set aside, whatever its score; a held-out drop the effect
itself does not give is credited to it only as far as the training error falls, and one whose
training drop the refit keeps without it is read as the base's as well; the split."""

from dataclasses import dataclass

import pytest

from hbis.errors import ConfigError
from hbis.loop.core import AcceptanceRule, probe_score, run_rounds, split_tests


@dataclass(frozen=True)
class Effect:
    name: str
    family: str
    also: tuple = ()


@dataclass(frozen=True)
class Fit:
    sse: float
    heldout: float
    effects: tuple = ()


class Hand:
    """Probe outcomes, refits and held-out errors given as tables."""

    def __init__(self, probes, heldout, absent=()):
        self.probes, self.held, self.absent = probes, heldout, set(absent)
        self.refitted = []

    def candidates(self, current):
        return [e for e in (Effect("a", "friction.velocity"), Effect("b", "structure.damping"),
                            Effect("c", "sensor.offset")) if e not in current.effects]

    def probe(self, current, e):
        return self.probes[e.name], None, {}

    def sse(self, fit):
        return fit.sse

    def explainable(self, fit):
        return fit.sse

    def signature(self, current, e, values):
        return f"{e.name}: not in the residual" if e.name in self.absent else None

    def refit(self, current, e, values, probe):
        self.refitted.append(e.name)
        return Fit(self.probes[e.name], self.held[e.name], current.effects + (e,))

    def heldout(self, fit):
        return fit.heldout

    without: dict = {}  # held-out error of each refit with its effect at its null value (None: not measured)

    def heldout_without(self, fit, e):
        return self.without.get(e.name)

    def train_error(self, fit):
        return fit.sse

    train_null: dict = {}  # training error of each refit with its effect at its null value (None: not measured)

    def train_without(self, fit, e):
        return self.train_null.get(e.name)

    def delta_bic(self, current, fit):
        return -10.0

    sizes: dict = {}  # parameters of each effect (1 when not given)

    def n_parameters(self, fit):
        return sum(self.sizes.get(e.name, 1) for e in fit.effects)

    def polish(self, fit):
        return Fit(fit.sse, fit.heldout, fit.effects)

    def values(self, fit):
        return {}

    def readings(self, fit, e):
        return {}


def test_a_probe_above_its_start_is_an_optimiser_failure_and_is_never_refitted():
    problem = Hand({"a": 0.5, "b": 1.2, "c": 0.9}, {"a": 8.0, "b": 5.0, "c": 9.9})
    r = run_rounds(problem, Fit(1.0, 10.0), max_rounds=1)
    status = {c.name: c.status for c in r.records}
    assert status["b"] == "optimiser failure" and "b" not in problem.refitted
    assert [e.name for e in r.added] == ["a"]
    # c: refitted, but 10.0 -> 9.9 % is short of the 0.3-pp drop the rule asks (3 % of 10)
    assert status["c"] == "rejected"
    assert probe_score(1.0, 1.2) == pytest.approx((-0.2, False))


def test_a_tie_between_families_is_ambiguous_and_a_clear_margin_a_runner_up():
    # both accepted; a and c held-out 8.00 and 8.05 (tie margin 1 % of 10 = 0.1 pp)
    r = run_rounds(Hand({"a": 0.5, "b": 0.9, "c": 0.6}, {"a": 8.0, "b": 9.9, "c": 8.05}), Fit(1.0, 10.0),
                   max_rounds=1)
    (amb,) = r.ambiguities
    assert amb.families == ("friction.velocity", "sensor.offset") and amb.margin_pp == pytest.approx(0.05)
    r = run_rounds(Hand({"a": 0.5, "b": 0.9, "c": 0.6}, {"a": 8.0, "b": 9.9, "c": 9.0}), Fit(1.0, 10.0),
                   max_rounds=1, rule=AcceptanceRule())
    assert r.ambiguities == () and r.runner_up == (("c", pytest.approx(1.0)),)


def test_of_tied_candidates_the_one_with_fewer_parameters_is_added():
    # a 8.00 % with three parameters, c 8.05 % with one: within the tie margin (0.1 pp) the data
    # cannot prefer a, so c is added, a is its runner-up ahead of it, and the tie is still stated;
    # outside the margin (c 9.0 %) the lower error wins whatever the sizes
    problem = Hand({"a": 0.5, "b": 0.9, "c": 0.6}, {"a": 8.0, "b": 9.9, "c": 8.05})
    problem.sizes = {"a": 3, "c": 1}
    r = run_rounds(problem, Fit(1.0, 10.0), max_rounds=1)
    assert [e.name for e in r.added] == ["c"]
    (a,) = [rec for rec in r.records if rec.name == "a"]
    assert a.status == "runner-up" and a.reason.startswith("accepted, 0.05 pp ahead of c, within the tie margin")
    (amb,) = r.ambiguities
    assert amb.names == ("c", "a") and amb.margin_pp == pytest.approx(0.05)
    assert r.runner_up == (("a", pytest.approx(0.05)),)
    problem = Hand({"a": 0.5, "b": 0.9, "c": 0.6}, {"a": 8.0, "b": 9.9, "c": 9.0})
    problem.sizes = {"a": 3, "c": 1}
    assert [e.name for e in run_rounds(problem, Fit(1.0, 10.0), max_rounds=1).added] == ["a"]


class NoHeldout(Hand):
    """No validation data: the BIC alone ranks (ΔBIC given per candidate)."""

    def __init__(self, probes, dbic):
        super().__init__(probes, {n: None for n in probes})
        self.dbic = dbic

    def delta_bic(self, current, fit):
        return self.dbic[fit.effects[-1].name]


def test_without_heldout_data_the_bic_ranks_and_the_margin_is_in_bic():
    r = run_rounds(NoHeldout({"a": 0.5, "b": 0.9, "c": 0.6}, {"a": -30.0, "b": 4.0, "c": -12.0}),
                   Fit(1.0, None), max_rounds=1)
    assert [e.name for e in r.added] == ["a"] and r.ambiguities == ()
    assert r.runner_up == (("c", pytest.approx(18.0)),)
    (c,) = [c for c in r.records if c.name == "c"]
    assert c.status == "runner-up" and c.reason.startswith("accepted, 18.00 in BIC behind a")


def test_a_candidate_without_its_signature_is_set_aside_whatever_its_score():
    # c removes most of the misfit (score 0.6) and would win on held-out, but its signature is absent
    problem = Hand({"a": 0.5, "b": 0.9, "c": 0.4}, {"a": 8.0, "b": 9.9, "c": 7.0}, absent={"c"})
    r = run_rounds(problem, Fit(1.0, 10.0), max_rounds=1)
    (c,) = [rec for rec in r.records if rec.name == "c"]
    assert c.status == "signature absent" and c.reason == "c: not in the residual"
    assert c.score == pytest.approx(0.6) and "c" not in problem.refitted
    assert [e.name for e in r.added] == ["a"]


def test_split_checks_the_ids_and_completes_one_list_with_the_rest():
    ids = ["01", "02", "03"]
    first = lambda ids: (ids[:1], ids[1:2])  # noqa: E731
    assert split_tests(ids, None, None, first) == (["01"], ["02"])
    assert split_tests(ids, ["03"], None, first) == (["03"], ["01", "02"])
    with pytest.raises(ConfigError, match="unknown"):
        split_tests(ids, ["04"], None, first)
    with pytest.raises(ConfigError, match="both"):
        split_tests(ids, ["01"], ["01"], first)


class OneForm(Hand):
    """Candidate a's form is also the mechanism of another family."""

    def candidates(self, current):
        return [e for e in (Effect("a", "rubber.smooth_hysteresis", ("rubber.amplitude",)),
                            Effect("c", "sensor.offset")) if e not in current.effects]


def test_an_added_form_of_two_families_is_reported_as_both():
    r = run_rounds(OneForm({"a": 0.5, "c": 0.9}, {"a": 8.0, "c": 9.9}), Fit(1.0, 10.0), max_rounds=1)
    assert [e.name for e in r.added] == ["a"]
    (amb,) = r.ambiguities
    assert amb.families == ("rubber.smooth_hysteresis", "rubber.amplitude") and amb.margin_pp is None
    d = amb.as_dict()
    assert d["statement"].startswith("rubber.smooth_hysteresis or rubber.amplitude: the form of a is")
    assert "constant amplitudes" in d["separating_test"]
    # not added, no ambiguity: the form's second reading is stated only for an effect the loop adds
    r = run_rounds(OneForm({"a": 0.5, "c": 0.9}, {"a": 9.99, "c": 9.9}), Fit(1.0, 10.0), max_rounds=1)
    assert r.added == () and r.ambiguities == ()


class Reading(Hand):
    """Candidate a reads as another family at its fitted values (the reason names the final fit)."""

    def readings(self, fit, e):
        return {"structure.damping": f"at the final fit's sse {fit.sse}"} if e.name == "a" else {}


def test_a_reading_of_the_fitted_values_is_stated_with_its_reason_on_the_final_model():
    r = run_rounds(Reading({"a": 0.5, "b": 0.95, "c": 0.9}, {"a": 8.0, "b": 9.95, "c": 9.9}), Fit(1.0, 10.0),
                   max_rounds=2)
    assert [e.name for e in r.added] == ["a"]
    (amb,) = r.ambiguities
    assert amb.families == ("friction.velocity", "structure.damping") and amb.margin_pp is None
    assert amb.as_dict()["statement"] == f"friction.velocity or structure.damping: at the final fit's sse {r.final.sse}"
    assert "saturates" in amb.separating_test


def test_a_heldout_drop_the_effect_does_not_give_itself_is_its_own_only_as_far_as_the_training_error_falls():
    # all three pass the rule (held-out 10 -> 8.0, 7.0, 8.5 %; ΔBIC -10). With its effect at its
    # null value, a's refit still gives 8.0 % and c's 7.0 %: neither effect lowers the held-out
    # error itself. a's refit halves the training misfit (50 % against the held-out 20 %): the
    # shared parameters generalise because a removed what biased them, and a is accepted; c's
    # lowers it by 5 % against the held-out 30 %, and c is rejected. b's own share (9.9 - 8.5 =
    # 1.4 pp) reaches the rule's 0.3 pp
    problem = Hand({"a": 0.5, "b": 0.8, "c": 0.95}, {"a": 8.0, "b": 8.5, "c": 7.0})
    problem.without = {"a": 8.0, "b": 9.9, "c": 7.0}
    r = run_rounds(problem, Fit(1.0, 10.0), max_rounds=1, top_k=3)
    status = {rec.name: rec for rec in r.records}
    assert status["c"].status == "rejected"
    assert status["c"].reason.endswith("(5 % against the held-out 30 %): the rest comes from what was refitted with it")
    assert "the effect itself lowers the held-out error by 0.00 pp (needs 0.30)" in status["c"].reason
    assert [e.name for e in r.added] == ["a"] and status["b"].status == "runner-up"
    assert "(50 % against the held-out 20 %)" in status["a"].reason


def test_a_training_drop_the_effect_does_not_give_itself_is_reported_as_the_bases():
    # as above, a's refit halves the training misfit (1.0 -> 0.5) and leaves the held-out error
    # where it is with a at its null value; but with a at its null value the refit's training
    # misfit is 0.51 as well: a lowers it by 0.01 where the rule's drop from 1.0 is 0.2 (its
    # 0.2-pp floor), so both drops came from what was refitted with a. a is still added (the
    # training share holds) and reported as "family or base"; b's null value gives 0.9: its own
    # training drop (0.4) leaves it without that reading
    problem = Hand({"a": 0.5, "b": 0.5, "c": 0.95}, {"a": 8.0, "b": 8.2, "c": 9.9})
    problem.without = {"a": 8.0, "b": 8.2}
    problem.train_null = {"a": 0.51, "b": 0.9}
    for first, carried in (("a", True), ("b", False)):
        problem.held = {"a": 8.0, "b": 8.2, "c": 9.9} if first == "a" else {"a": 8.4, "b": 8.0, "c": 9.9}
        r = run_rounds(problem, Fit(1.0, 10.0), max_rounds=1, top_k=2)
        status = {rec.name: rec for rec in r.records}
        assert [e.name for e in r.added] == [first] and status[first].status == "accepted"
        base_readings = [a for a in r.ambiguities if a.families[1] == "base"]
        if carried:
            (amb,) = base_readings
            assert amb.names == ("a", "a") and amb.families == ("friction.velocity", "base")
            assert "what was refitted with the effect on its own" in amb.separating_test
            assert amb.reason.startswith("with a at its null value the refit's training error is 0.51 % (the refit "
                                         "0.50 %: the effect itself lowers it by 0.01 pp, the rule's drop is 0.20)")
            assert "but with a at its null value" in status["a"].reason
        else:
            assert base_readings == [] and "but with" not in status["b"].reason
