"""Calibration recovers a hidden mock robot model from the routine's recording, for each preset."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from calibration_run import record_routine

from colony.errors import ConfigError
from colony.hardware.arena import load_arena
from colony.hardware.model_fit import fit_actuators, fit_robot
from colony.commands.calibrate import records_of
from colony.learning.dataset import load_dataset
from colony.sim.model_kernels import sensor_response
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import preset

SPEC = RobotSpec(dt=0.02)
LINK_CYCLES = 1
"""A recorded action goes out with the next cycle: one cycle of latency the simulator's step does not have."""

TOLERANCE = {
    "wheel_gain": 0.02, "wheel_offset_wu_s": 0.01, "dead_band_wu_s": 0.01, "lag_s": 0.02, "wheel_base_wu": 0.01,
    "curve_wu": 0.03, "noise_relative": 0.15, "ceiling_wu": 0.05, "dropout": 0.01, "speed_limit_wu_s": 0.02,
}
"""How close the fit must come to the hidden model (units of each parameter)."""


@pytest.fixture(scope="module", params=["ideal", "worn", "ir-sensors"])
def fitted(request, tmp_path_factory):
    truth = preset(request.param)
    path = record_routine(tmp_path_factory.mktemp(request.param) / "cal.cds", load_arena("bench"), (truth,), seed=3)
    dataset = load_dataset(path)
    records, period, _ = records_of(dataset)
    return truth, fit_robot(records, load_arena("bench"), RobotSpec(dt=period)), records[0]


def test_the_actuators_are_recovered(fitted):
    truth, fit, _ = fitted
    model = fit.model.mean
    assert model.latency_cycles == truth.latency_cycles + LINK_CYCLES
    for name in ("wheel_gain", "wheel_offset_wu_s", "dead_band_wu_s", "lag_s"):
        assert np.allclose(getattr(model, name), getattr(truth, name), atol=TOLERANCE[name]), name


def _reached(model, wheel: int) -> float:
    """The fastest a wheel of ``model`` is told to turn by the routine's full-speed spins (both ways), cells/s."""
    top = SPEC.max_wheel_speed
    return max(abs(model.wheel_gain[wheel] * c + model.wheel_offset_wu_s[wheel]) for c in (top, -top))


def test_each_wheels_speed_limit_is_recovered_where_the_full_speed_spins_reach_it(fitted):
    """worn's limits (1.8, 1.6) are below gain x top command (1.84 both ways; 1.63 back only): measured, each
    within its tolerance and its standard error; ideal and ir-sensors have none (inf), and the fit says so."""
    truth, fit, _ = fitted
    model, errors = fit.model.mean, fit.model.standard_error["speed_limit_wu_s"]
    for wheel, side in enumerate(("left", "right")):
        if truth.speed_limit_wu_s[wheel] < _reached(truth, wheel):
            assert model.speed_limit_wu_s[wheel] == pytest.approx(truth.speed_limit_wu_s[wheel],
                                                                 abs=TOLERANCE["speed_limit_wu_s"]), side
            assert 0 < errors[wheel] < 0.01
            assert abs(model.speed_limit_wu_s[wheel] - truth.speed_limit_wu_s[wheel]) <= 5 * errors[wheel] + 2e-3
            assert any(note.startswith(f"speed limit, {side} wheel: {model.speed_limit_wu_s[wheel]:.4g} cells/s")
                       for note in fit.notes)
        else:
            assert math.isinf(model.speed_limit_wu_s[wheel]) and errors[wheel] == 0.0, side
            assert any(note.startswith(f"speed limit, {side} wheel: not measured (inf)") for note in fit.notes)
    assert fit.model.mean.period_s == pytest.approx(0.02)  # the latency counts the recording's cycles


def test_a_limit_the_full_speed_spins_do_not_reach_stays_inf_and_one_they_do_is_measured(tmp_path):
    truth = preset("worn").replace(speed_limit_wu_s=(1.75, 1.7))  # the right wheel reaches 1.63 at most
    path = record_routine(tmp_path / "cal.cds", load_arena("bench"), (truth,), seed=4)
    records, period, _ = records_of(load_dataset(path))
    fit = fit_actuators(records, RobotSpec(dt=period))
    left, right = fit.model.mean.speed_limit_wu_s
    assert left == pytest.approx(1.75, abs=TOLERANCE["speed_limit_wu_s"]) and math.isinf(right)
    assert any("right wheel: not measured (inf); at full speed the wheel reached 1.63" in note for note in fit.notes)
    # A recording of the routine before it had full-speed spins: the limits are not measured, and the fit says why.
    cut = [dataclasses.replace(r, **{k: getattr(r, k)[:int(np.argmax(r.kinds == "top"))]
                                     for k in ("commands", "travel", "readings", "valid", "kinds")}) for r in records]
    old = fit_actuators(cut, RobotSpec(dt=period))
    assert all(math.isinf(v) for v in old.model.mean.speed_limit_wu_s)
    assert sum("no full-speed step" in note for note in old.notes) == 2
    assert old.model.mean.wheel_gain == pytest.approx(fit.model.mean.wheel_gain, abs=1e-3)


def test_the_wheel_base_is_recovered(fitted):
    truth, fit, _ = fitted
    expected = truth.wheel_base_wu if truth.wheel_base_wu is not None else SPEC.wheel_base
    assert fit.model.mean.wheel_base_wu == pytest.approx(expected, abs=TOLERANCE["wheel_base_wu"])


def test_the_sensor_curve_noise_ceiling_and_dropouts_are_recovered(fitted):
    truth, fit, record = fitted
    model = fit.model.mean
    nearest = float(np.min(fit.residuals["distance"]))
    far = min(truth.ceiling_wu, SPEC.max_range) - 0.05
    d = np.linspace(nearest, far, 60)
    exact = dict(noise_sd_wu=0.0, dropout_probability=0.0)
    error = np.abs(sensor_response(model.replace(**exact), d, SPEC) - sensor_response(truth.replace(**exact), d, SPEC))
    assert error.max() < TOLERANCE["curve_wu"]
    if truth.noise_sd_wu > 0:
        assert model.noise_sd_wu == pytest.approx(truth.noise_sd_wu, rel=TOLERANCE["noise_relative"])
    else:
        assert model.noise_sd_wu < 0.005  # the wire's millimetre steps only
    if math.isinf(truth.ceiling_wu):
        assert math.isinf(model.ceiling_wu)
    else:
        assert model.ceiling_wu == pytest.approx(truth.ceiling_wu, abs=TOLERANCE["ceiling_wu"])
    assert model.dropout_probability == pytest.approx(truth.dropout_probability, abs=TOLERANCE["dropout"])


def test_a_dead_zone_nearer_than_the_data_is_said_to_be_unmeasured(fitted):
    truth, fit, _ = fitted
    nearest = float(np.min(fit.residuals["distance"]))
    if truth.dead_zone_wu < nearest:
        assert fit.model.mean.dead_zone_wu == 0.0
        assert any("dead zone" in note and "not measured" in note for note in fit.notes)
    else:
        assert fit.model.mean.dead_zone_wu == pytest.approx(truth.dead_zone_wu, abs=0.05)


def test_every_fitted_parameter_has_a_standard_error_that_covers_the_truth(fitted):
    truth, fit, _ = fitted
    errors = fit.model.standard_error
    for name in ("wheel_gain", "wheel_offset_wu_s", "lag_s", "wheel_base_wu", "response_reading_wu", "noise_sd_wu",
                 "dropout_probability"):
        assert name in errors and np.all(np.isfinite(errors[name])), name
    gains = np.asarray(fit.model.mean.wheel_gain)
    assert np.all(np.abs(gains - truth.wheel_gain) <= 5 * np.asarray(errors["wheel_gain"]) + 2e-3)


def test_the_fit_residuals_are_the_models_own(fitted):
    """The reported range residuals are the fitted model's mean readings minus the recorded ones."""
    truth, fit, _ = fitted
    r = fit.residuals["readings"]
    assert len(r) == fit.samples["readings"] > 1000
    assert fit.rms["readings"] == pytest.approx(float(np.sqrt(np.mean(r ** 2))))
    assert fit.rms["readings"] < max(3 * truth.noise_sd_wu, 0.01)


def test_the_curve_nearer_than_the_readings_goes_on_as_a_line_not_flat(fitted):
    """A maze robot's walls are often nearer than the routine's nearest reading; the fitted simulator must not read them
    as that far (a flat table there read every wall within a cell as a cell away)."""
    truth, fit, _ = fitted
    if truth.response_distance_wu or truth.dead_zone_wu:  # a nonlinear near response is not a line: not measured
        return
    nearest = float(np.min(fit.residuals["distance"]))
    d = np.linspace(0.1, nearest, 30)
    exact = dict(noise_sd_wu=0.0, dropout_probability=0.0)
    error = np.abs(sensor_response(fit.model.mean.replace(**exact), d, SPEC) - d)
    assert error.max() < 0.05
    assert len(fit.model.standard_error["response_reading_wu"]) == len(fit.model.mean.response_reading_wu)
    assert any("not measured" in note and "line of its first two points" in note for note in fit.notes)


def test_the_near_extension_follows_the_first_segment_and_stops_at_zero():
    from colony.hardware.model_fit import _extend_near
    from colony.sim.robot_model import RobotModel

    rising = RobotModel(response_distance_wu=(1.0, 1.5, 2.0), response_reading_wu=(0.7, 1.3, 1.8))
    model, errors, first = _extend_near(rising, (0.1, 0.2, 0.3), 5.0)
    assert first == 1.0
    assert model.response_distance_wu == (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0)
    assert np.allclose(model.response_reading_wu, (0.0, 0.0, 0.1, 0.4, 0.7, 1.3, 1.8))  # 0.7 + 1.2 (d - 1), at least 0
    assert errors == (0.1, 0.1, 0.1, 0.1, 0.1, 0.2, 0.3)
    falling = RobotModel(response_distance_wu=(0.5, 1.0), response_reading_wu=(3.0, 2.0))
    model, _, _ = _extend_near(falling, (0.1, 0.1), 5.0)
    assert np.allclose(model.response_reading_wu, (4.0, 3.5, 3.0, 2.0))
    model, _, _ = _extend_near(falling, (0.1, 0.1), 3.8)
    assert np.allclose(model.response_reading_wu, (3.8, 3.5, 3.0, 2.0))  # no reading beyond the sensors' reach
    whole = RobotModel(response_distance_wu=(0.0, 1.0), response_reading_wu=(0.0, 1.0))
    assert _extend_near(whole, (0.1, 0.1), 5.0) == (whole, (0.1, 0.1), 0.0)


def test_a_run_whose_wheels_stood_still_is_refused_saying_why(tmp_path):
    path = record_routine(tmp_path / "cal.cds", load_arena("bench"), (preset("ideal"),), seed=5)
    records, period, _ = records_of(load_dataset(path))
    still = [dataclasses.replace(r, travel=np.zeros_like(r.travel)) for r in records]  # a watchdog stopped them
    with pytest.raises(ConfigError, match=r"robots \[1\]: the wheels hardly moved .* Record the routine again"):
        fit_actuators(still, RobotSpec(dt=period))


def test_pooled_robots_meet_no_lag_carried_over_from_one_records_spins_into_the_next(tmp_path):
    truth = preset("worn").replace(lag_s=(0.3, 0.3))  # a long lag: a spin's tail would outlast the rest after it
    path = record_routine(tmp_path / "cal.cds", load_arena("bench"), (truth, truth), seed=4)
    records, period, _ = records_of(load_dataset(path))
    pooled = fit_actuators(records, RobotSpec(dt=period)).model.mean
    assert pooled.wheel_gain == pytest.approx(truth.wheel_gain, abs=1e-3)
    assert pooled.lag_s == pytest.approx(truth.lag_s, abs=2e-3)


def test_a_wheel_that_stalls_in_the_full_speed_spins_is_refused_saying_why(tmp_path):
    path = record_routine(tmp_path / "cal.cds", load_arena("bench"), (preset("worn"),), seed=4)
    records, period, _ = records_of(load_dataset(path))
    record = records[0]
    first = int(np.argmax(record.kinds == "top"))
    travel = np.array(record.travel, dtype=np.float64)
    travel[first:, 0] = travel[first, 0]  # the left wheel stops turning from the first spin on
    with pytest.raises(ConfigError, match=r"left wheel turned at 0 cells/s in the full-speed spins.*record the "
                                          r"routine again"):
        fit_actuators([dataclasses.replace(record, travel=travel)], RobotSpec(dt=period))


def test_a_plateau_is_the_full_speed_cycles_after_the_latency_and_the_settling():
    from colony.hardware.model_fit import RobotRecord, _plateaus

    kinds = np.array(["step"] * 5 + ["top"] * 8 + ["rest"] * 4 + ["top"] * 8 + ["rest"] * 4)
    commands = np.zeros((len(kinds), 2))
    commands[5:13] = (2.0, -2.0)
    commands[17:25] = (-2.0, 2.0)
    commands[:5] = (1.5, 1.5)  # a step just before the spins
    applied = np.concatenate([np.zeros((1, 2)), commands[:-1]])  # a recorded action drives the next cycle
    record = RobotRecord(1, commands, np.zeros((len(kinds), 2)), np.zeros((len(kinds), 7)), np.ones(len(kinds), bool),
                         kinds, 0.02, 100.0)
    plateaus = _plateaus(record, applied, 0, latency=1, settle=3)
    assert np.flatnonzero(plateaus[1.0]).tolist() == [10, 11, 12, 13, 14]  # applied 6..13, late by one: 7..14
    assert np.flatnonzero(plateaus[-1.0]).tolist() == [22, 23, 24, 25, 26]
    right = _plateaus(record, applied, 1, latency=0, settle=0)
    assert np.flatnonzero(right[-1.0]).tolist() == list(range(6, 14))
    assert np.flatnonzero(right[1.0]).tolist() == list(range(18, 26))
    assert _plateaus(dataclasses.replace(record, kinds=np.where(kinds == "top", "step", kinds)), applied, 0, 1, 3) == {}
