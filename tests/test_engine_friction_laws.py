"""Speed-dependent slider friction against the independent simulator of the
``augusta-twin-vfriction`` dataset (its truth file holds the noise-free response)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import shared_path
from engine_cases import augusta_config

import hbis
from hbis.engine import Release, simulate_model
from hbis.engine.batch import BatchModel, simulate_batch
from hbis.errors import ModelError
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, VelocityDependentSliders


def _twin_building(truth, tid):
    eff = truth["undeclared_effect"]
    p = truth["tests"][tid]["params"]
    dm = truth["declared_model"]["superstructure"]
    sc = p["m_total"] / 2400.0
    ss = Superstructure.from_modal(np.array(dm["masses_t_at_2400"][1:]) * sc, dm["fixed_base_freq_hz"],
                                   dm["damping_ratio"], dm["mode_shapes_columns"])
    sliders = (VelocityDependentSliders(eff["mu_min"], eff["mu_max"], eff["v_ref"], p["N_kN"]),)
    return Building(dm["masses_t_at_2400"][0] * sc, ss, (BilinearBearing(p["k0"], p["k1"], p["Q"], 16),), sliders)


@pytest.mark.parametrize("tid", ["09", "05"])
def test_velocity_friction_matches_the_independent_simulator(tid):
    truth = json.loads(shared_path("augusta-twin-vfriction", "truth.json").read_text())
    assert truth["undeclared_effect"]["kind"] == "velocity-friction"
    tr = truth["tests"][tid]["true_response"]
    res = simulate_model(_twin_building(truth, tid), Release(truth["tests"][tid]["params"]["u0"], 0.02), 0.001, 6.0)
    assert res.u[-1, 0] == pytest.approx(tr["u_res_end_of_record_m"], abs=5e-6)
    assert res.u[:, 0].min() == pytest.approx(tr["u_min_m"], abs=5e-6)
    assert np.abs(res.v[:, 0]).max() == pytest.approx(tr["peak_base_velocity_mps"], rel=2e-4)
    final = tr["energy_final_kNm"]
    assert res.energy.friction[-1] == pytest.approx(final["E_fric"], rel=1e-3)
    assert res.energy.plastic_rubber[-1] == pytest.approx(final["E_hyst"], rel=1e-3)
    assert res.energy_balance_error <= 1e-5
    # the push was held by the breakaway capacity mu_min N (truth: 69.5 kN)
    assert res.F_f[0, 0] == pytest.approx(truth["tests"][tid]["scenario"]["isolation_at_release"]["F_f"])


def test_equal_coefficients_are_coulomb():
    cfg = augusta_config()
    b = cfg.building
    vd = replace(b, sliders=(VelocityDependentSliders(0.0113, 0.0113, 0.05, 13900.0),))
    r1, r2 = hbis.simulate(cfg), hbis.simulate(replace(cfg, building=vd))
    assert np.abs(r1.u - r2.u).max() <= 1e-12


def test_batch_and_backends_take_speed_dependent_friction():
    truth = json.loads(shared_path("augusta-twin-vfriction", "truth.json").read_text())
    b = _twin_building(truth, "09")
    load = Release(0.1011, 0.02)
    single = simulate_model(b, load, 0.001, 3.0)
    batch = simulate_batch(BatchModel.from_buildings([b, b]), load, 0.001, 3.0)
    assert np.abs(batch.u[1] - single.u).max() <= 1e-12
    daqp = simulate_model(b, load, 0.001, 3.0, solver="daqp")
    assert np.abs(daqp.u - single.u).max() <= 1e-6


def test_slider_law_validation():
    with pytest.raises(ModelError, match="v_ref_mps"):
        VelocityDependentSliders(0.005, 0.016, 0.0, 100.0)
    with pytest.raises(ModelError, match="mu_static"):
        VelocityDependentSliders(0.005, 0.016, 0.03, 100.0, mu_static=-1)
    with pytest.raises(ModelError, match="sliders"):
        Building(1.0, None, (), (BilinearBearing(2, 1, 1),))
    assert CoulombSliders(0.01, 100.0, 2).law == (200.0, 0.01, 0.01, 1.0, 0.01)
