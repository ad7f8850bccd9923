"""Record-set scaling to the NTC08 rule: mean spectrum ≥ 90 % of the code spectrum on 0.15 s – 1.2·T_is."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import DATA
from hbis.earthquake.code import ntc08_spectrum
from hbis.earthquake.scaling import scale_to_code, scaling_periods
from hbis.earthquake.spectra import response_spectrum
from hbis.errors import ModelError
from hbis.io.ground_motion import read_ground_motion

GM = DATA / "ground_motions"
FILES = ("RSN6_IMPVALL.I_I-ELC180-hor1.AT2", "RSN125_FRIULI_A-TMZ000.AT2", "RSN1111_KOBE_NIS000.AT2")
T_IS = 2.44
SPEC = ntc08_spectrum(0.289, 2.40, 0.50, soil="C")
# Between check periods the mean may dip below the bound; the module documents < 0.1 %.
GRID_DIP = 1e-3


@pytest.fixture(scope="module")
def records():
    return [read_ground_motion(GM / f) for f in FILES]


def _dense_ratio(records, factors):
    """min over 1500 log-spaced periods of mean(scaled PSA)/S_e, computed afresh on scaled records."""
    periods = np.geomspace(0.15, 1.2 * T_IS, 1500)
    mean = np.mean([response_spectrum(r.scaled(f).acc, r.dt, periods).psa for r, f in zip(records, factors)], axis=0)
    return float(np.min(mean / SPEC.psa(periods)))


@pytest.mark.parametrize("rule", ["common", "per-record"])
def test_rule_holds_and_factor_is_the_smallest(records, rule):
    result = scale_to_code(records, SPEC, T_IS, rule=rule)
    assert result.min_ratio == pytest.approx(0.9, abs=1e-12)  # touches the bound at the critical period
    assert result.periods[0] == pytest.approx(0.15) and result.periods[-1] == pytest.approx(1.2 * T_IS)
    assert _dense_ratio(records, result.factors) >= 0.9 * (1.0 - GRID_DIP)
    assert _dense_ratio(records, result.factors * (1.0 - 2 * GRID_DIP)) < 0.9  # any smaller scaling fails


def test_common_rule_one_factor_inverse_to_record_amplitude(records):
    result = scale_to_code(records, SPEC, T_IS, rule="common")
    assert np.ptp(result.factors) == 0.0
    doubled = scale_to_code([r.scaled(2.0) for r in records], SPEC, T_IS, rule="common")
    np.testing.assert_allclose(doubled.factors, result.factors / 2.0, rtol=1e-12)


def test_per_record_factors_equalise_log_average_ratio(records):
    """s_i ∝ exp(mean_T ln(S_e/PSA_i)) on the log grid: check the ratios s_i/s_0 independently."""
    result = scale_to_code(records, SPEC, T_IS, rule="per-record")
    grid = scaling_periods(SPEC, T_IS)
    code = SPEC.psa(grid)
    log_avg = [np.mean(np.log(code / response_spectrum(r.acc, r.dt, grid).psa)) for r in records]
    np.testing.assert_allclose(result.factors / result.factors[0], np.exp(np.array(log_avg) - log_avg[0]), rtol=1e-10)


def test_invalid_requests(records):
    with pytest.raises(ModelError, match="unknown rule"):
        scale_to_code(records, SPEC, T_IS, rule="max")
    with pytest.raises(ModelError, match="empty"):
        scale_to_code([], SPEC, T_IS)
    with pytest.raises(ModelError, match="scaling range"):
        scale_to_code(records, SPEC, 0.1)
