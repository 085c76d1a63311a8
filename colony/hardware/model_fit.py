"""Fit a robot model to a calibration routine's recording: least squares, with a standard error for each parameter.

Two fits, each where its data speak:

* **Actuators**, per wheel, from odometry alone: each cycle's wheel travel against the commands
  sent, through the model of :func:`colony.hardware.robot_physics.actuate`. Latency (whole cycles)
  and the dead band (where the slow ramp leaves rest) are chosen by profile, the lag by a bounded
  search, gain and offset by linear least squares; then ``scipy.optimize.least_squares`` refines
  the continuous ones together and its Jacobian gives their standard errors.
* **Kinematics and sensors** from the range readings: the robot's path is dead-reckoned from its
  odometry and the arena's start pose with the effective wheel base, the true distances are cast
  in the known map, and the sensor curve (scale, exponent, bias, dead zone) and the wheel base
  are fitted to the readings; the ceiling is the readings' clipped top, the noise the residuals'
  spread, the dropout rate the share of readings lost where the curve promised one.

Arrays per robot (T cycles of the recording, in step order): ``commands`` (T, 2) cells/s sent
in the next cycle (the recording's actions), ``travel`` (T, 2) odometry mm, ``readings`` (T, S)
cells, ``valid`` (T,) bool.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, signal

from colony.errors import ConfigError
from colony.hardware.arena import Arena
from colony.sim import kernels
from colony.sim.robot import RobotSpec

__all__ = ["RobotRecord", "Fit", "fit_actuators", "fit_sensors", "fit_robot", "dead_reckon", "MAX_LATENCY"]

MAX_LATENCY = 8
"""Largest latency, in cycles, the fit considers."""
_DROPPED = 1e-6
"""A reading this close to the robot's reach is a dropout (or no echo), not a distance."""


@dataclass(frozen=True, slots=True)
class RobotRecord:
    """One robot's calibration run (see the module docstring for the arrays)."""

    robot_id: int
    commands: np.ndarray
    travel: np.ndarray
    readings: np.ndarray
    valid: np.ndarray
    kinds: np.ndarray
    period_s: float
    cell_mm: float


@dataclass(frozen=True, slots=True)
class Fit:
    """Fitted parameters (as :mod:`colony.hardware.mock_models` names them), their standard errors,
    and the residuals of each part (for the report and its plots)."""

    params: dict[str, object]
    errors: dict[str, object]
    residuals: dict[str, np.ndarray] = field(default_factory=dict)
    rms: dict[str, float] = field(default_factory=dict)
    samples: dict[str, int] = field(default_factory=dict)


def _increments(record: RobotRecord) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) wheel speeds of each cycle from odometry (cells/s; NaN where unknown) and (T, 2) the command
    that drove it (the one sent the cycle before)."""
    travel = np.asarray(record.travel, dtype=np.float64) / record.cell_mm
    speed = np.full_like(travel, np.nan)
    speed[1:] = np.diff(travel, axis=0) / record.period_s
    applied = np.zeros_like(travel)
    applied[1:] = np.asarray(record.commands, dtype=np.float64)[:-1]
    return speed, applied


def _lagged(u: np.ndarray, alpha: float) -> np.ndarray:
    """First-order lag of a command sequence from rest: y_k = y_{k-1} + alpha (u_k - y_{k-1})."""
    return signal.lfilter([alpha], [1.0, -(1.0 - alpha)], u)


def _delayed(u: np.ndarray, latency: int) -> np.ndarray:
    return np.concatenate([np.zeros(latency), u[: len(u) - latency]]) if latency else u


def _wheel_prediction(u: np.ndarray, gain: float, offset: float, dead_band: float, alpha: float,
                      latency: int) -> np.ndarray:
    d = _delayed(u, latency)
    target = np.where(np.abs(d) <= dead_band, 0.0, gain * d + offset * np.sign(d))
    return _lagged(target, alpha)


def _alpha(lag_s: float, period_s: float) -> float:
    return 1.0 if lag_s <= 0 else -math.expm1(-period_s / lag_s)


def _wheel_fit(speed: np.ndarray, u: np.ndarray, period_s: float, latency: int) -> tuple[float, dict[str, float]]:
    """Best SSR and parameters of one wheel at a given latency: dead band by profile, lag by bounded search,
    gain and offset by linear least squares."""
    known = np.isfinite(speed)
    levels = np.unique(np.round(np.abs(u[u != 0]), 6))
    levels = levels[levels <= 0.3]
    bands = np.concatenate([[0.0], 0.5 * (levels[1:] + levels[:-1]) if len(levels) > 1 else []])
    bands = bands[:: max(1, len(bands) // 40)]
    best = (math.inf, {})
    for band in bands:
        d = _delayed(u, latency)
        moving = np.abs(d) > band
        basis = np.stack([np.where(moving, d, 0.0), np.where(moving, np.sign(d), 0.0)], axis=1)

        def ssr(lag_s: float) -> tuple[float, np.ndarray]:
            alpha = _alpha(lag_s, period_s)
            columns = np.stack([_lagged(basis[:, 0], alpha), _lagged(basis[:, 1], alpha)], axis=1)[known]
            coef, *_ = np.linalg.lstsq(columns, speed[known], rcond=None)
            return float(np.sum((columns @ coef - speed[known]) ** 2)), coef

        found = optimize.minimize_scalar(lambda lag: ssr(lag)[0], bounds=(0.0, 1.0), method="bounded",
                                         options={"xatol": 1e-4})
        lag = float(found.x) if ssr(float(found.x))[0] <= ssr(0.0)[0] else 0.0
        value, coef = ssr(lag)
        if value < best[0]:
            best = (value, {"gain": float(coef[0]), "offset": float(coef[1]), "dead_band": float(band), "lag_s": lag})
    return best


def fit_actuators(records: Sequence[RobotRecord]) -> Fit:
    """Gain, offset, dead band and lag of each wheel and the latency, from odometry (module docstring);
    several robots' records are fitted as one (pooled)."""
    parts = [_increments(record) for record in records]
    speed = np.concatenate([p[0] for p in parts])
    applied = np.concatenate([p[1] for p in parts])
    period = records[0].period_s
    per_latency = []
    for latency in range(MAX_LATENCY + 1):
        wheels = [_wheel_fit(speed[:, w], applied[:, w], period, latency) for w in (0, 1)]
        per_latency.append((wheels[0][0] + wheels[1][0], latency, [w[1] for w in wheels]))
    total, latency, wheels = min(per_latency, key=lambda item: item[0])
    params: dict[str, object] = {"latency": latency}
    errors: dict[str, object] = {"latency": 0}
    residuals = []
    for name in ("gain", "offset", "dead_band", "lag_s"):
        params[name] = [0.0, 0.0]
        errors[name] = [0.0, 0.0]
    for w, found in enumerate(wheels):
        known = np.isfinite(speed[:, w])
        u = applied[:, w]

        def residual(theta: np.ndarray) -> np.ndarray:
            gain, offset, lag = theta
            return (_wheel_prediction(u, gain, offset, found["dead_band"], _alpha(max(lag, 0.0), period), latency)
                    - speed[:, w])[known]

        start = np.array([found["gain"], found["offset"], found["lag_s"]])
        solved = optimize.least_squares(residual, start, bounds=([1e-3, -1.0, 0.0], [10.0, 1.0, 2.0]),
                                        x_scale=[0.1, 0.01, 0.01], diff_step=1e-4)
        r = solved.fun
        dof = max(1, len(r) - 4)
        sigma2 = float(r @ r) / dof
        cov = _covariance(solved.jac, sigma2)
        gain, offset, lag = solved.x
        for i, name in enumerate(("gain", "offset", "lag_s")):
            params[name][w] = float((gain, offset, lag)[i])  # type: ignore[index]
            errors[name][w] = float(math.sqrt(max(cov[i, i], 0.0)))  # type: ignore[index]
        params["dead_band"][w] = found["dead_band"]  # type: ignore[index]
        errors["dead_band"][w] = _band_error(u, found["dead_band"])  # type: ignore[index]
        residuals.append(r)
    joined = np.concatenate(residuals)
    return Fit(params, errors, {"odometry": joined}, {"odometry": float(np.sqrt(np.mean(joined ** 2)))},
               {"odometry": int(len(joined))})


def _band_error(u: np.ndarray, band: float) -> float:
    """Half the gap between the command levels around the chosen dead band: what the data cannot tell apart."""
    levels = np.unique(np.round(np.abs(u[u != 0]), 6))
    below = levels[levels <= band]
    above = levels[levels > band]
    low = below.max() if len(below) else 0.0
    high = above.min() if len(above) else band
    return float(0.5 * (high - low))


def _covariance(jac: np.ndarray, sigma2: float) -> np.ndarray:
    """sigma^2 (J^T J)^-1 by the pseudo-inverse (a parameter the data do not reach gets a huge or nan error)."""
    jtj = jac.T @ jac
    try:
        return sigma2 * np.linalg.pinv(jtj)
    except np.linalg.LinAlgError:
        return np.full_like(jtj, np.nan)


def dead_reckon(record: RobotRecord, start: tuple[float, float, float], wheel_base: float) -> np.ndarray:
    """(T, 3) poses from the start pose and each cycle's odometry, turning as wheels ``wheel_base`` apart."""
    travel = np.asarray(record.travel, dtype=np.float64) / record.cell_mm
    step = np.zeros_like(travel)
    step[1:] = np.nan_to_num(np.diff(travel, axis=0))
    forward = 0.5 * (step[:, 0] + step[:, 1])
    turn = (step[:, 1] - step[:, 0]) / wheel_base
    heading = start[2] + np.cumsum(turn)
    middle = heading - 0.5 * turn  # the chord of an arc points along its middle heading
    x = start[0] + np.cumsum(forward * np.cos(middle))
    y = start[1] + np.cumsum(forward * np.sin(middle))
    return np.stack([x, y, np.arctan2(np.sin(heading), np.cos(heading))], axis=1)


def _true_distances(arena: Arena, poses: np.ndarray, spec: RobotSpec) -> np.ndarray:
    """(T, S) distances from each pose along each sensor to the arena's walls, cells, capped at the reach."""
    out = np.empty((len(poses), spec.num_sensors), dtype=np.float32)
    cos_a, sin_a = kernels.sensor_directions(spec.sensor_angles)
    solid = np.ascontiguousarray(arena.world.solid)
    kernels.sense(solid, arena.world.cell_size, np.ascontiguousarray(poses), cos_a, sin_a,
                  spec.max_range / arena.world.cell_size, spec.radius, False, out)
    return out.astype(np.float64)


_SENSOR_KINDS = ("rest", "approach", "retreat", "spin")


def _wall_part(record: RobotRecord) -> RobotRecord:
    """The routine's part before the wheel steps: dead reckoning there starts from the known pose."""
    kinds = np.asarray(record.kinds)
    first_step = np.flatnonzero(~np.isin(kinds, _SENSOR_KINDS))
    end = int(first_step[0]) if len(first_step) else len(kinds)
    return RobotRecord(record.robot_id, record.commands[:end], record.travel[:end], record.readings[:end],
                       record.valid[:end], record.kinds[:end], record.period_s, record.cell_mm)


def fit_sensors(records: Sequence[RobotRecord], arena: Arena, spec: RobotSpec) -> Fit:
    """Wheel base and the range sensors' curve, dead zone, ceiling, noise and dropout rate (module docstring);
    several robots' records are fitted as one (pooled)."""
    parts = [_wall_part(record) for record in records]
    readings = np.concatenate([np.asarray(p.readings, dtype=np.float64) for p in parts])
    usable = np.concatenate([np.asarray(p.valid, dtype=bool) for p in parts])[:, None] & np.isfinite(readings)
    dropped = usable & (readings >= spec.max_range - _DROPPED)
    kept = usable & ~dropped
    if kept.sum() < 50:
        raise ConfigError(f"robots {[r.robot_id for r in records]}: only {int(kept.sum())} valid readings in the routine's wall and "
                          "spin part; calibration needs the whole routine (--routine calibrate without --steps)")
    top = float(readings[kept].max())
    at_top = kept & (readings >= top - 1e-6)
    ceiling = top if at_top.sum() >= 5 and top < spec.max_range - 0.05 else spec.max_range
    fitted = kept & (readings < ceiling - 1e-6)

    cache: dict[float, np.ndarray] = {}

    def distances(wheel_base: float) -> np.ndarray:
        if wheel_base not in cache:
            poses = np.concatenate([dead_reckon(part, arena.start, wheel_base) for part in parts])
            cache.clear()  # one at a time: the search moves on
            cache[wheel_base] = _true_distances(arena, poses, spec)
        return cache[wheel_base]

    def curve_residual(theta: np.ndarray, distance: np.ndarray, rows: np.ndarray) -> np.ndarray:
        scale, exponent, bias, dead_zone = theta
        value = np.clip(scale * np.maximum(distance, dead_zone) ** exponent + bias, 0.0, ceiling)
        use = fitted & (distance < spec.max_range - 1e-6) & (value < ceiling - 1e-6)
        chosen = fitted & rows[:, None]
        return np.where(use, value - readings, 0.0)[chosen]

    every = np.ones(len(readings), dtype=bool)

    def residual(theta: np.ndarray) -> np.ndarray:
        return curve_residual(theta[:4], distances(float(theta[4])), every)

    lower = [0.2, 0.3, -1.0, 0.0, 0.5 * spec.wheel_base]
    upper = [5.0, 3.0, 1.0, 1.0, 2.0 * spec.wheel_base]
    robust = {"loss": "soft_l1", "f_scale": 0.1, "diff_step": 1e-3}

    def curve(rows: np.ndarray, wheel_base: float) -> optimize.OptimizeResult:
        distance = distances(wheel_base)
        best = None
        for dead_zone in (0.0, 0.3, 0.5):  # the dead zone's gradient is flat until it reaches the data: start on both sides
            solved = optimize.least_squares(curve_residual, np.array([1.0, 1.0, 0.0, dead_zone]),
                                            args=(distance, rows), bounds=(lower[:4], upper[:4]),
                                            x_scale=[0.1, 0.1, 0.05, 0.05], **robust)
            if best is None or solved.cost < best.cost:
                best = solved
        return best

    straight = np.concatenate([np.isin(p.kinds, ("approach", "retreat")) | (np.cumsum(p.kinds == "spin") == 0)
                               for p in parts])
    # The curve first, on the straight runs (their headings hardly depend on the wheel base), then the wheel
    # base by profile over the spins (their headings wrap: a local search from the drawing's would stop short),
    # refined, the curve again on every reading, and a last joint step for the standard errors.
    theta = curve(straight, spec.wheel_base).x
    bases = np.linspace(lower[4], upper[4], 61)
    costs = [float(np.sum(np.minimum(curve_residual(theta, distances(b), every) ** 2, 0.25))) for b in bases]
    i = int(np.argmin(costs))
    found = optimize.minimize_scalar(
        lambda b: float(np.sum(np.minimum(curve_residual(theta, distances(b), every) ** 2, 0.25))),
        bounds=(bases[max(i - 1, 0)], bases[min(i + 1, len(bases) - 1)]), method="bounded", options={"xatol": 1e-5})
    wheel_base = float(found.x)
    theta = curve(every, wheel_base).x
    best = optimize.least_squares(residual, np.append(theta, wheel_base), bounds=(lower, upper),
                                  x_scale=[0.1, 0.1, 0.05, 0.05, 0.002], max_nfev=20, **robust)
    r = best.fun
    nonzero = r[r != 0.0]
    dof = max(1, len(nonzero) - 5)
    sigma2 = float(nonzero @ nonzero) / dof
    cov = _covariance(best.jac, sigma2)
    errors_list = [float(math.sqrt(max(c, 0.0))) for c in np.diag(cov)]
    distance = distances(float(best.x[4]))
    expected = usable & (distance < spec.max_range - 1e-6)
    dropout = float((dropped & expected).sum() / max(1, expected.sum()))
    noise = float(math.sqrt(sigma2))
    scale, exponent, bias, dead_zone, wheel_base = (float(v) for v in best.x)
    if not (fitted & (distance < dead_zone)).any():
        dead_zone, errors_list[3] = 0.0, float("nan")  # the readings came no closer: not measured
    n = int(expected.sum())
    params = {"scale": scale, "exponent": exponent, "bias": bias, "dead_zone": dead_zone, "wheel_base": wheel_base,
              "noise": noise, "ceiling": ceiling, "dropout": dropout}
    errors = {"scale": errors_list[0], "exponent": errors_list[1], "bias": errors_list[2], "dead_zone": errors_list[3],
              "wheel_base": errors_list[4], "noise": noise / math.sqrt(2 * max(1, dof)),
              "ceiling": 0.0 if ceiling < spec.max_range else float("nan"),
              "dropout": math.sqrt(max(dropout * (1 - dropout), 1e-12) / max(1, n))}
    return Fit(params, errors, {"readings": nonzero, "distance": distance[fitted][r != 0.0]},
               {"readings": noise}, {"readings": int(len(nonzero))})


def _masked(residual: np.ndarray, fitted: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The residuals (one per fitted reading) of the readings in ``rows`` only."""
    return residual[np.broadcast_to(rows[:, None], fitted.shape)[fitted]]


def fit_robot(records: Sequence[RobotRecord], arena: Arena, spec: RobotSpec) -> Fit:
    """Both fits of one robot's record (or of several robots' records, pooled)."""
    actuators = fit_actuators(records)
    sensors = fit_sensors(records, arena, spec)
    params = {**actuators.params, **sensors.params, "max_speed": [spec.max_wheel_speed] * 2}
    errors = {**actuators.errors, **sensors.errors, "max_speed": [float("nan")] * 2}
    return Fit(params, errors, {**actuators.residuals, **sensors.residuals}, {**actuators.rms, **sensors.rms},
               {**actuators.samples, **sensors.samples})
