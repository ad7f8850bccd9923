"""config_toml: an identified building written as a config file and read back."""

from __future__ import annotations

import numpy as np
import pytest

import hbis
from hbis.config import Config, config_toml, parse_config
from hbis.engine import Release
from hbis.errors import ConfigError
from hbis.model import Building, StiffeningSpring, VelocityDependentSliders, ViscousDamper
from hbis.model.sensors import SensorEffect
from engine_cases import augusta_config

import tomllib


def test_round_trip_gives_the_same_building_and_the_same_response(tmp_path):
    cfg = augusta_config()
    b = cfg.building
    # a damper and a stiffening spring too, so every device kind of the schema is written
    b = Building(b.base_mass, b.superstructure, b.bearings, b.sliders, (ViscousDamper(123.4, 2),),
                 (StiffeningSpring(250.0, 0.07, 2.0, count=16),))
    path = tmp_path / "model.toml"
    path.write_text(config_toml(b, Release(0.1011, 0.02), 0.001, 2.0, story_heights_m=(4.25, 3.0, 3.0),
                                comment="two\nlines"))
    back = hbis.load_config(path)
    ref, got = b.assemble(), back.building.assemble()
    for name in ("M", "C", "K"):  # repr of every float: exact
        assert np.array_equal(getattr(ref, name), getattr(got, name)), name
    assert np.array_equal(ref.springs, got.springs)
    assert back.story_heights_m == (4.25, 3.0, 3.0) and back.load == Release(0.1011, 0.02)
    r1 = hbis.simulate(parse_config(tomllib.loads(path.read_text())))
    r0 = hbis.simulate(Config(b, Release(0.1011, 0.02), 0.001, 2.0))
    np.testing.assert_array_equal(r1.u, r0.u)


def test_velocity_sliders_and_sensors_round_trip_and_what_the_schema_cannot_say_is_refused():
    cfg = augusta_config()
    b = cfg.building
    vf = Building(b.base_mass, b.superstructure, b.bearings,
                  (VelocityDependentSliders(0.005, 0.016, 0.03, 13900.0, mu_static=0.007),))
    sensors = (SensorEffect("3FL-X", 1.05, 0.004, 0.01), SensorEffect("u_b", offset=-2e-4))
    back = parse_config(tomllib.loads(config_toml(vf, Release(0.1, 0.02), 0.001, 1.0, sensors=sensors)))
    assert back.building.sliders == vf.sliders and back.sensors == sensors
    with pytest.raises(ConfigError, match="release"):
        config_toml(b, object(), 0.001, 1.0)
    # a velocity-dependent slider needs its whole law, and no Coulomb mu beside it
    text = config_toml(vf, Release(0.1, 0.02), 0.001, 1.0).replace("v_ref_mps = 0.03\n", "mu = 0.01\n")
    with pytest.raises(ConfigError, match="velocity-dependent slider"):
        parse_config(tomllib.loads(text))


def test_sensor_reading_is_gain_times_the_late_motion_plus_offset():
    dt = 0.001
    t = np.arange(3000) * dt
    x = np.sin(2 * np.pi * 1.5 * t)
    got = SensorEffect("c", 0.9, 0.02, 0.3).apply(x, dt)
    np.testing.assert_allclose(got[20:], 0.9 * np.sin(2 * np.pi * 1.5 * (t[20:] - 0.02)) + 0.3, atol=1e-12)


def test_sensor_correction_recovers_the_motion_from_its_reading():
    # the reading computed in closed form (not by apply); the correction reads it between samples,
    # so the error is the linear interpolation's, h²/8·max|x''|
    dt, lag = 0.001, 0.0234
    w = 2 * np.pi * 1.5
    t = np.arange(3000) * dt
    reading = 0.9 * np.sin(w * (t - lag)) + 0.3
    got = SensorEffect("c", 0.9, lag, 0.3).correct(reading, dt)
    keep = t < t[-1] - lag
    np.testing.assert_allclose(got[keep], np.sin(w * t[keep]), atol=dt**2 / 8 * w**2 * 1.01)
    assert np.all(got[~keep] == (reading[-1] - 0.3) / 0.9)  # past the record: its last sample held
