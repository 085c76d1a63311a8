"""Fit a robot model (:class:`~colony.sim.robot_model.RobotModel`) to a calibration routine's recording:
least squares, with a standard error for each parameter.

Two fits, each where its data speak:

* **Actuators**, per wheel, from odometry alone: each cycle's wheel speed against the commands
  sent. Latency (whole cycles) and the dead band (where the slow ramp leaves rest) are chosen by
  profile, the lag by a bounded search, gain and offset by linear least squares; then
  ``scipy.optimize.least_squares`` refines gains, offsets and lags together through the model's
  own equations (:func:`colony.sim.model_kernels.actuator_response`), and its Jacobian gives their
  standard errors (sigma^2 (J^T J)^-1). All of this leaves out the routine's last part, the
  full-speed spins, from which each wheel's speed limit comes: where a wheel's plateau (after six
  lag time constants) falls short of that model's unlimited response by more than three standard
  errors (batch means) and 0.5%, the limit at which the model's response has the plateau's mean;
  inf, and a note saying it is not measured, where gain x command never reaches one.
* **Kinematics and sensors** from the range readings: the robot's path is dead-reckoned from its
  odometry and the arena's start pose with the effective wheel base, the true distances are cast
  in the known map, and the response table (readings at fixed distances), the dead zone and the
  wheel base are fitted to the readings, refined through
  :func:`colony.sim.model_kernels.sensor_response`; the ceiling is where readings stop, the noise
  the residuals' spread, the dropout rate the share of readings lost short of the ceiling. Nearer
  than the nearest reading (and no dead zone seen) the table goes on as the line of its first two
  points, not flat: a maze brings walls nearer than the routine does.

Arrays per robot (T cycles of the recording, in step order): ``commands`` (T, 2) cells/s sent in
the next cycle (the recording's actions), ``travel`` (T, 2) odometry mm, ``readings`` (T, S)
cells, ``valid`` (T,) bool. A latency counts cycles from a recorded action to the motion it
causes, so it includes the one cycle a recorded action waits to be sent.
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
from colony.sim.model_kernels import actuator_response, sensor_response
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel, RobotModelDistribution

__all__ = ["RobotRecord", "Fit", "fit_actuators", "fit_sensors", "fit_robot", "dead_reckon", "MAX_LATENCY",
           "CURVE_DISTANCES"]

MAX_LATENCY = 8
"""Largest latency, in cycles, the fit considers."""
CURVE_DISTANCES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)
"""Distances of the fitted response table, cells (those the data reach)."""
_MIN_GAIN = 0.05
"""A wheel whose odometry follows the commands less than this did not run the routine (a stopped robot)."""
_NEAR_REACH = 0.1
"""A ceiling this close to the sensors' reach is noise clipped at the reach (readings past it are lost anyway)."""
_LOST = 1e-6
"""A reading this close to the robot's reach is lost (a dropout, or beyond the ceiling), not a distance."""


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
    """A fitted model with each parameter's standard error (``model.standard_error``; NaN where the routine
    does not measure it), and the residuals of each part (for the report and its plots)."""

    model: RobotModelDistribution
    residuals: dict[str, np.ndarray] = field(default_factory=dict)
    rms: dict[str, float] = field(default_factory=dict)
    samples: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


def _increments(record: RobotRecord) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) wheel speeds of each cycle from odometry (cells/s; NaN where unknown) and (T, 2) the command
    that drove it (the action recorded the cycle before)."""
    travel = np.asarray(record.travel, dtype=np.float64) / record.cell_mm
    speed = np.full_like(travel, np.nan)
    speed[1:] = np.diff(travel, axis=0) / record.period_s
    applied = np.zeros_like(travel)
    applied[1:] = np.asarray(record.commands, dtype=np.float64)[:-1]
    return speed, applied


def _lagged(u: np.ndarray, alpha: float) -> np.ndarray:
    """First-order lag of a sequence from rest: y_k = y_{k-1} + alpha (u_k - y_{k-1})."""
    return signal.lfilter([alpha], [1.0, -(1.0 - alpha)], u)


def _delayed(u: np.ndarray, latency: int) -> np.ndarray:
    return np.concatenate([np.zeros(latency), u[: len(u) - latency]]) if latency else u


def _alpha(lag_s: float, period_s: float) -> float:
    return 1.0 if lag_s <= 0 else -math.expm1(-period_s / lag_s)


def _levels(u: np.ndarray) -> np.ndarray:
    return np.unique(np.round(np.abs(u[u != 0]), 6))


def _wheel_profile(speed: np.ndarray, u: np.ndarray, period_s: float, latency: int,
                   bands: np.ndarray | None = None) -> tuple[float, dict[str, float]]:
    """Best SSR and parameters of one wheel at a given latency: dead band by profile over ``bands`` (default:
    the command levels up to 0.4 cells/s), lag by bounded search, gain and offset by linear least squares."""
    known = np.isfinite(speed)
    if bands is None:
        levels = _levels(u)
        low = levels[levels <= 0.4]
        bands = np.concatenate([[0.0], low[1:]]) if len(low) else np.array([0.0])  # a band between two levels
        bands = bands[:: max(1, len(bands) // 30)]
    d = _delayed(u, latency)
    best: tuple[float, dict[str, float]] = (math.inf, {})
    for band in bands:
        moving = np.abs(d) >= band
        basis = np.stack([np.where(moving, d, 0.0), np.where(moving, 1.0, 0.0)], axis=1)

        def ssr(lag_s: float) -> tuple[float, np.ndarray]:
            alpha = _alpha(lag_s, period_s)
            columns = np.stack([_lagged(basis[:, 0], alpha), _lagged(basis[:, 1], alpha)], axis=1)[known]
            coef = _solve(columns, speed[known])
            return float(np.sum((columns @ coef - speed[known]) ** 2)), coef

        found = optimize.minimize_scalar(lambda lag: ssr(lag)[0], bounds=(0.0, 1.0), method="bounded",
                                         options={"xatol": 1e-4})
        lag = float(found.x) if ssr(float(found.x))[0] <= ssr(0.0)[0] else 0.0
        value, coef = ssr(lag)
        if value < best[0]:
            best = (value, {"gain": float(coef[0]), "offset": float(coef[1]), "band": float(band), "lag": lag})
    return best


def _solve(basis: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear least squares by the normal equations (small, well-posed systems; a tiny ridge keeps a column
    the data do not reach at zero)."""
    gram = basis.T @ basis
    gram[np.diag_indices_from(gram)] += 1e-9 * max(1.0, float(np.trace(gram)) / len(gram))
    return np.linalg.solve(gram, basis.T @ values)


def _band_profile(speed: np.ndarray, u: np.ndarray, period_s: float, latency: int) -> dict[str, float]:
    """One wheel's parameters with the dead band profiled on about 30 command levels, then on every level
    next to the best of them (the ramp's levels are a few thousandths of a cell/s apart)."""
    levels = _levels(u)
    low = levels[levels <= 0.4]
    bands = np.concatenate([[0.0], low[1:]]) if len(low) else np.array([0.0])  # a band between two levels
    stride = max(1, len(bands) // 30)
    _, coarse = _wheel_profile(speed, u, period_s, latency, bands[::stride])
    i = int(np.searchsorted(bands, coarse["band"]))
    return _wheel_profile(speed, u, period_s, latency, bands[max(0, i - stride):i + stride + 1])[1]


def _covariance(jac: np.ndarray, sigma2: float) -> np.ndarray:
    """sigma^2 (J^T J)^-1, by the pseudo-inverse."""
    return sigma2 * np.linalg.pinv(jac.T @ jac)


def _errors(solved: optimize.OptimizeResult, extra_dof: int = 0) -> tuple[np.ndarray, float]:
    r = solved.fun
    dof = max(1, len(r) - len(solved.x) - extra_dof)
    sigma2 = float(r @ r) / dof
    return np.sqrt(np.maximum(np.diag(_covariance(solved.jac, sigma2)), 0.0)), sigma2


def _band_error(u: np.ndarray, band: float) -> float:
    """Half the gap between the command levels about the chosen dead band: what the data cannot tell apart."""
    levels = _levels(u)
    below = levels[levels < band]
    above = levels[levels >= band]
    low = below.max() if len(below) else 0.0
    high = above.min() if len(above) else band
    return float(0.5 * (high - low))


def fit_actuators(records: Sequence[RobotRecord], spec: RobotSpec) -> Fit:
    """Gains, offsets, dead bands and lags of the wheels and the latency, from odometry (module docstring);
    several robots' records are fitted as one (pooled)."""
    parts = [_increments(record) for record in records]
    # The full-speed spins (from the first on) wait for the speed limit: the other parameters are fitted without them.
    speed = np.concatenate([np.where(_from_top(record)[:, None], np.nan, p[0]) for record, p in zip(records, parts)])
    # ...and their commands as rest, so a spin's lag does not run on into the next record's cycles (pooled).
    applied = np.concatenate([np.where(_from_top(record)[:, None], 0.0, p[1]) for record, p in zip(records, parts)])
    period = records[0].period_s
    # The latency by profile with a coarse dead band (the steps dominate the fit), then the band at it.
    coarse = np.array([0.0, 0.1, 0.2])
    candidates: list[tuple[float, int]] = []
    for latency in range(MAX_LATENCY + 1):
        cost = sum(_wheel_profile(speed[:, w], applied[:, w], period, latency, coarse)[0] for w in (0, 1))
        candidates.append((cost, latency))
    latency = min(candidates)[1]
    wheels: list[dict[str, float]] = [_band_profile(speed[:, w], applied[:, w], period, latency) for w in (0, 1)]
    known = np.isfinite(speed).all(axis=1)
    bands = (wheels[0]["band"], wheels[1]["band"])
    at_spec = RobotSpec(dt=period, max_wheel_speed=spec.max_wheel_speed, wheel_base=spec.wheel_base)
    limit = float(spec.max_wheel_speed) + 1.0  # above any target: the routine does not reach a wheel's own limit

    def model_of(theta: np.ndarray) -> RobotModel:
        return RobotModel(wheel_gain=(theta[0], theta[1]), wheel_offset_wu_s=(theta[2], theta[3]),
                          dead_band_wu_s=bands, lag_s=(max(theta[4], 0.0), max(theta[5], 0.0)),
                          latency_cycles=latency, speed_limit_wu_s=(limit, limit))

    top = float(spec.max_wheel_speed)

    def predicted(theta: np.ndarray) -> np.ndarray:
        # The model's actuator equations over whole arrays (colony.sim.model_kernels.actuator_response, which
        # gives the reported residuals, is their reference); the records join at rest.
        out = np.empty_like(applied)
        for w in (0, 1):
            d = np.clip(_delayed(applied[:, w], latency), -top, top)
            target = np.where(np.abs(d) < bands[w], 0.0, np.clip(theta[w] * d + theta[2 + w], -limit, limit))
            out[:, w] = _lagged(target, _alpha(max(theta[4 + w], 0.0), period))
        return out

    def residual(theta: np.ndarray) -> np.ndarray:
        return (predicted(theta) - speed)[known].ravel()

    start = np.array([wheels[0]["gain"], wheels[1]["gain"], wheels[0]["offset"], wheels[1]["offset"],
                      wheels[0]["lag"], wheels[1]["lag"]])
    if not (start[:2] > _MIN_GAIN).all():
        raise ConfigError(f"robots {[r.robot_id for r in records]}: the wheels hardly moved under the routine's "
                          f"commands (gains {start[0]:.3g}, {start[1]:.3g}); was the run stopped (watchdog trips, an "
                          "emergency stop in the collection tool's summary)? Record the routine again")
    solved = optimize.least_squares(residual, start, bounds=([1e-3, 1e-3, -1, -1, 0, 0], [10, 10, 1, 1, 2, 2]),
                                    x_scale=[0.1, 0.1, 0.01, 0.01, 0.01, 0.01], diff_step=1e-4)
    errors, _ = _errors(solved)
    model = model_of(solved.x).replace(speed_limit_wu_s=(math.inf, math.inf), period_s=period)
    limits, limit_errors, limit_notes = _speed_limits(model, records, parts, at_spec)
    model = model.replace(speed_limit_wu_s=limits)
    # The reported residuals come from the model itself, each record run from rest.
    r = np.concatenate([(actuator_response(model, applied_i, at_spec) - speed_i)[np.isfinite(speed_i).all(axis=1)]
                        for speed_i, applied_i in parts]).ravel()
    standard_error = {
        "wheel_gain": (errors[0], errors[1]), "wheel_offset_wu_s": (errors[2], errors[3]),
        "lag_s": (errors[4], errors[5]),
        "dead_band_wu_s": tuple(_band_error(applied[:, w], bands[w]) for w in (0, 1)),
        "latency_cycles": 0.0,
        "speed_limit_wu_s": limit_errors,
    }
    return Fit(RobotModelDistribution(model, standard_error), {"odometry": r},
               {"odometry": float(np.sqrt(np.mean(r ** 2)))}, {"odometry": int(len(r))},
               ("latency: chosen by profile over 0..8 cycles (whole cycles, no standard error)", *limit_notes))


def _from_top(record: RobotRecord) -> np.ndarray:
    """(T,) bool: the cycles from the routine's first full-speed spin (kind ``top``) on."""
    top = np.asarray(record.kinds) == "top"
    return np.cumsum(top) > 0


def _plateaus(record: RobotRecord, applied: np.ndarray, wheel: int, latency: int, settle: int) -> dict[float, np.ndarray]:
    """Direction (+1, -1) -> (T,) bool: the cycles of ``record`` where ``wheel`` has run at its full-speed command
    (with ``latency``) for at least ``settle`` cycles."""
    top = _from_top(record)
    commands = np.abs(np.asarray(record.commands, dtype=np.float64)[np.asarray(record.kinds) == "top", wheel])
    if not len(commands) or commands.max() <= 0:
        return {}
    level = float(commands.max())
    d = _delayed(applied[:, wheel], latency)
    out = {}
    for sign in (1.0, -1.0):
        at = top & np.isclose(d, sign * level, rtol=0, atol=1e-9)
        # Cycles since the run of full-speed commands began: index minus the index of the run's first cycle.
        index = np.arange(len(at))
        start = np.maximum.accumulate(np.where(at, np.where(np.concatenate([[True], ~at[:-1]]), index, 0), 0))
        out[sign] = at & (index - start >= settle)
    return out


_CHUNKS = 4
"""Each plateau's cycles are split into this many runs whose means give the plateau's standard error (batch
means: successive odometry increments share their quantisation, so the cycles are not independent)."""
_SHORTFALL = 0.005
"""A plateau short of the unlimited response by less than this share of it is within the gain's own error."""
_MIN_PLATEAU = 10
"""Fewest settled cycles a plateau needs."""


def _speed_limits(model: RobotModel, records: Sequence[RobotRecord], parts: Sequence[tuple[np.ndarray, np.ndarray]],
                  spec: RobotSpec) -> tuple[tuple[float, float], tuple[float, float], list[str]]:
    """Each wheel's speed limit from the full-speed plateaus: where the wheel settles short of the model's unlimited
    response (gain x command + offset, through its lag) by more than three standard errors and
    :data:`_SHORTFALL`, the limit at which the model's response over the plateau has the measured mean; inf
    (not measured) elsewhere. Returns the limits, their standard errors (0 where inf) and a note per wheel."""
    unlimited = [actuator_response(model, applied, spec) for _, applied in parts]
    limits, errors, notes = [math.inf, math.inf], [0.0, 0.0], []
    for wheel, side in enumerate(("left", "right")):
        settle = math.ceil(6 * model.lag_s[wheel] / spec.dt)
        plateaus = [_plateaus(record, applied, wheel, model.latency_cycles, settle)
                    for record, (_, applied) in zip(records, parts)]
        if not any(plateaus):
            notes.append(f"speed limit, {side} wheel: not measured (inf); the recording has no full-speed step "
                         "(record the routine again)")
            continue
        found, reached = [], []
        for sign in (1.0, -1.0):
            rows = [(p[sign] & np.isfinite(speed[:, wheel]), speed[:, wheel], free[:, wheel])
                    for p, (speed, _), free in zip(plateaus, parts, unlimited) if sign in p]
            if sum(int(m.sum()) for m, _, _ in rows) < _MIN_PLATEAU:
                continue
            measured = np.concatenate([v[m] for m, v, _ in rows])
            free = np.concatenate([f[m] for m, _, f in rows])
            chunks = [c.mean() for m, v, f in rows if m.sum() >= _CHUNKS
                      for c in np.array_split((v - f)[m], _CHUNKS)]
            error = float(np.std(chunks, ddof=1) / math.sqrt(len(chunks))) if len(chunks) > 1 else math.inf
            shortfall = sign * float(free.mean() - measured.mean())
            reached.append(abs(float(measured.mean())))
            if shortfall > max(3 * error, _SHORTFALL * abs(float(free.mean()))):
                found.append((_limit_at(model, wheel, sign * float(measured.mean()), parts, plateaus, sign, spec),
                              error, "forward" if sign > 0 else "back"))
        if not reached:
            notes.append(f"speed limit, {side} wheel: not measured (inf); the full-speed step is too short to settle "
                         f"through a {model.lag_s[wheel]:.3g} s lag")
        elif not found:
            notes.append(f"speed limit, {side} wheel: not measured (inf); at full speed the wheel reached "
                         f"{max(reached):.3g} cells/s, what gain x command gives, so no limit below it")
        else:
            weights = np.array([1.0 / max(e, 1e-9) ** 2 for _, e, _ in found])
            limits[wheel] = float(np.sum(weights * [v for v, _, _ in found]) / weights.sum())
            errors[wheel] = float(1.0 / math.sqrt(weights.sum())) if min(e for _, e, _ in found) > 1e-9 else 0.0
            notes.append(f"speed limit, {side} wheel: {limits[wheel]:.4g} cells/s, from the full-speed plateau "
                         f"({' and '.join(d for _, _, d in found)}), where gain x command exceeds it")
    return (limits[0], limits[1]), (errors[0], errors[1]), notes


def _limit_at(model: RobotModel, wheel: int, mean: float, parts: Sequence[tuple[np.ndarray, np.ndarray]],
              plateaus: Sequence[dict[float, np.ndarray]], sign: float, spec: RobotSpec) -> float:
    """The ``wheel``'s limit at which the model's mean response over the plateaus (direction ``sign``) is ``mean``
    (cells/s, in size)."""

    def short(limit: float) -> float:
        pair = tuple(limit if w == wheel else math.inf for w in (0, 1))
        limited = model.replace(speed_limit_wu_s=pair)
        values = np.concatenate([actuator_response(limited, applied, spec)[:, wheel][p[sign] & np.isfinite(v[:, wheel])]
                                 for (v, applied), p in zip(parts, plateaus) if sign in p])
        return sign * float(values.mean()) - mean

    top = abs(model.wheel_gain[wheel]) * float(spec.max_wheel_speed) + abs(model.wheel_offset_wu_s[wheel]) + 1.0
    if short(top) <= 0:
        return top
    if short(1e-3) > 0:  # slower than any limit explains: the wheel stalled or was held
        side = ("left", "right")[wheel]
        raise ConfigError(f"the {side} wheel turned at {mean:.3g} cells/s in the full-speed spins, slower than any "
                          "speed limit explains (it stalled or was held): free the robot and record the routine again")
    return float(optimize.brentq(short, 1e-3, top, xtol=1e-6))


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


def _hat_basis(d: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """(n, K) weights of piecewise-linear interpolation through ``knots`` (flat beyond the ends) at ``d``."""
    d = np.clip(d, knots[0], knots[-1])
    j = np.clip(np.searchsorted(knots, d, side="right"), 1, len(knots) - 1)
    f = (d - knots[j - 1]) / (knots[j] - knots[j - 1])
    out = np.zeros((len(d), len(knots)))
    rows = np.arange(len(d))
    out[rows, j - 1] = 1.0 - f
    out[rows, j] += f
    return out


def _ceiling(distance: np.ndarray, lost: np.ndarray, max_range: float) -> float:
    """The true distance from which readings are lost: fewest readings against it (lost short of it, seen beyond)."""
    order = np.argsort(distance)
    d, gone = distance[order], lost[order]
    seen_beyond = np.cumsum((~gone)[::-1])[::-1]  # readings seen at or beyond each distance
    lost_short = np.concatenate([[0], np.cumsum(gone)[:-1]])
    cost = lost_short + seen_beyond
    i = int(np.argmin(cost))
    if seen_beyond[-1] and cost[i] >= (gone.sum()):  # nothing is lost for being far: no ceiling
        return math.inf
    if i == 0 or d[i] >= max_range - _NEAR_REACH:
        return math.inf
    return float(0.5 * (d[i - 1] + d[i]))


def fit_sensors(records: Sequence[RobotRecord], arena: Arena, spec: RobotSpec) -> Fit:
    """Wheel base and the range sensors' table, dead zone, ceiling, noise and dropout rate (module docstring);
    several robots' records are fitted as one (pooled)."""
    parts = [_wall_part(record) for record in records]
    readings = np.concatenate([np.asarray(p.readings, dtype=np.float64) for p in parts])
    usable = np.concatenate([np.asarray(p.valid, dtype=bool) for p in parts])[:, None] & np.isfinite(readings)
    if usable.sum() < 50:
        raise ConfigError(f"robots {[r.robot_id for r in records]}: only {int(usable.sum())} valid readings in the "
                          "routine's wall and spin part; calibration needs the whole routine (--routine calibrate "
                          "without --steps)")
    lost = readings >= spec.max_range - _LOST
    cache: dict[float, np.ndarray] = {}

    def distances(wheel_base: float) -> np.ndarray:
        if wheel_base not in cache:
            poses = np.concatenate([dead_reckon(part, arena.start, wheel_base) for part in parts])
            cache.clear()
            cache[wheel_base] = _true_distances(arena, poses, spec)
        return cache[wheel_base]

    def table(distance: np.ndarray, ceiling: float, dead_zone: float, rows: np.ndarray):
        """Linear least squares of the table's readings; (residuals, readings, knots, mask of the fitted)."""
        short = usable & rows[:, None] & (distance < min(ceiling, spec.max_range - 1e-6))
        seen = short & ~lost
        d = np.maximum(distance[seen], dead_zone)
        low, top = (float(d.min()), float(d.max())) if d.size else (dead_zone, dead_zone + 1.0)
        grid = np.array(CURVE_DISTANCES)
        # Knots where the data are: from the dead zone (or the last table distance short of the nearest
        # reading) to the first one past the farthest; the curve is flat beyond its ends.
        first = max(dead_zone, grid[grid <= low].max(initial=dead_zone))
        inner = grid[(grid > first) & (grid < top)]
        beyond = grid[grid >= top]
        knots = np.unique(np.concatenate([[first], inner, beyond[:1] if len(beyond) else [top]]))
        if len(knots) < 2:
            knots = np.array([first, first + 1.0])
        basis = _hat_basis(d, knots)
        coef = _solve(basis, readings[seen])
        # A reading lost short of the ceiling or seen beyond it counts as a capped miss, so that no wheel
        # base or ceiling wins by pushing readings out of the fit.
        beyond_seen = usable & rows[:, None] & ~lost & ~short
        misses = int((short & lost).sum() + beyond_seen.sum())
        return basis @ coef - readings[seen], coef, knots, seen, misses

    every = np.ones(len(readings), dtype=bool)
    straight = np.concatenate([np.isin(p.kinds, ("approach", "retreat")) | (np.cumsum(p.kinds == "spin") == 0)
                               for p in parts])
    # The ceiling and the table first on the straight runs (their headings hardly depend on the wheel base),
    # then the wheel base by profile over the spins (their headings wrap: a local search would stop short).
    base = spec.wheel_base
    distance = distances(base)
    ceiling = _ceiling(distance[usable & straight[:, None]], lost[usable & straight[:, None]], spec.max_range)

    def robust_cost(fitted: tuple) -> float:
        return float(np.sum(np.minimum(fitted[0] ** 2, 0.04))) + 0.04 * fitted[4]

    def best_dead_zone(distance: np.ndarray, rows: np.ndarray) -> float:
        zones = np.linspace(0.0, 0.8, 33)
        return float(zones[int(np.argmin([robust_cost(table(distance, ceiling, z, rows)) for z in zones]))])

    zone = best_dead_zone(distance, straight)
    bases = np.linspace(0.5 * base, 2.0 * base, 61)
    costs = [robust_cost(table(distances(b), ceiling, zone, every)) for b in bases]
    i = int(np.argmin(costs))
    found = optimize.minimize_scalar(lambda b: robust_cost(table(distances(b), ceiling, zone, every)),
                                     bounds=(bases[max(i - 1, 0)], bases[min(i + 1, len(bases) - 1)]),
                                     method="bounded", options={"xatol": 1e-5})
    base = float(found.x)
    distance = distances(base)
    ceiling = _ceiling(distance[usable], lost[usable], spec.max_range)
    zone = best_dead_zone(distance, every)
    r, coef, knots, seen, _ = table(distance, ceiling, zone, every)
    # Outliers (a corner passed between two cycles) are left out of the last fit, not of the report.
    inliers = np.abs(r) < max(4.0 * 1.4826 * float(np.median(np.abs(r))), 1e-3)
    coef = np.maximum.accumulate(coef) if coef[-1] >= coef[0] else np.minimum.accumulate(coef)
    coef = np.maximum(coef, 0.0)

    def model_of(theta: np.ndarray) -> RobotModel:
        k = len(knots)
        readings_k = np.asarray(theta[:k])
        readings_k = np.maximum.accumulate(readings_k) if readings_k[-1] >= readings_k[0] else \
            np.minimum.accumulate(readings_k)
        return RobotModel(wheel_base_wu=float(theta[k + 1]), response_distance_wu=tuple(knots),
                          response_reading_wu=tuple(np.maximum(readings_k, 0.0)), dead_zone_wu=float(theta[k]),
                          ceiling_wu=ceiling)

    d_seen = seen.copy()
    d_seen[seen] = inliers

    def residual(theta: np.ndarray) -> np.ndarray:
        # The model's sensor equations over whole arrays (colony.sim.model_kernels.sensor_response, which gives
        # the reported residuals, is their reference).
        k = len(knots)
        dist = np.maximum(distances(float(theta[k + 1]))[d_seen], theta[k])
        return _hat_basis(dist, knots) @ theta[:k] - readings[d_seen]

    start = np.concatenate([coef, [zone, base]])
    k = len(knots)
    lower = np.concatenate([np.zeros(k), [0.0, 0.5 * spec.wheel_base]])
    upper = np.concatenate([np.full(k, spec.max_range), [max(0.0, knots[1] - 1e-6) if k > 1 else 1.0,
                                                         2.0 * spec.wheel_base]])
    start = np.clip(start, lower, upper)
    solved = optimize.least_squares(residual, start, bounds=(lower, upper), diff_step=1e-4, max_nfev=10 * (k + 2),
                                    x_scale=np.concatenate([np.full(k, 0.05), [0.02, 0.002]]))
    errors, sigma2 = _errors(solved)
    model = model_of(solved.x)
    distance = distances(float(solved.x[len(knots) + 1]))
    short = usable & (distance < min(ceiling, spec.max_range - 1e-6))
    dropout = float((lost & short).sum() / max(1, short.sum()))
    noise = math.sqrt(sigma2)
    n = int(short.sum())
    model = model.replace(noise_sd_wu=noise, dropout_probability=min(dropout, 0.99))
    notes = []
    nearest = float(np.min(distance[short & ~lost]))
    zone_seen = model.dead_zone_wu > nearest + 0.01
    table_errors = tuple(float(e) for e in errors[:k])
    if not zone_seen:
        model = model.replace(dead_zone_wu=0.0)
        notes.append(f"dead zone: none seen; the readings came no closer than {nearest:.3g} cells, so a dead zone "
                     "nearer than that is not measured")
        model, table_errors, extended = _extend_near(model, table_errors, spec.max_range)
        if extended:
            cells = f"{extended:g} cell{'' if extended == 1 else 's'}"
            notes.append(f"response nearer than {cells}: not measured; the curve goes on as the line of its "
                         "first two points (not flat at the nearest reading, which would read every nearer wall as "
                         f"{cells} away)")
    standard_error = {
        "response_reading_wu": table_errors,
        "dead_zone_wu": float(errors[k]) if zone_seen else math.nan,
        "wheel_base_wu": float(errors[k + 1]),
        "noise_sd_wu": noise / math.sqrt(2 * max(1, len(solved.fun) - k - 2)),
        "dropout_probability": math.sqrt(max(dropout * (1 - dropout), 1e-12) / max(1, n)),
    }
    if math.isfinite(ceiling):
        standard_error["ceiling_wu"] = 0.02  # the routine's distances step about this finely past it
    else:
        notes.append("ceiling: readings were seen out to the sensors' reach (none)")
    r = sensor_response(model.replace(noise_sd_wu=0.0, dropout_probability=0.0), distance[d_seen], spec) - readings[d_seen]
    return Fit(RobotModelDistribution(model, _finite(standard_error)), {"readings": r, "distance": distance[d_seen]},
               {"readings": float(np.sqrt(np.mean(r ** 2)))}, {"readings": int(len(r))}, tuple(notes))


def _extend_near(model: RobotModel, errors: tuple[float, ...],
                 max_range: float) -> tuple[RobotModel, tuple[float, ...], float]:
    """The response table with the :data:`CURVE_DISTANCES` short of its first knot prepended on the line of its first
    two points (readings within 0 and ``max_range``), each with the first knot's standard error; and that first
    knot's distance (0: nothing to extend)."""
    knots, readings = np.asarray(model.response_distance_wu), np.asarray(model.response_reading_wu)
    if len(knots) < 2:
        return model, errors, 0.0
    near = np.array([d for d in CURVE_DISTANCES if d < knots[0]])
    if not near.size:
        return model, errors, 0.0
    slope = (readings[1] - readings[0]) / (knots[1] - knots[0])
    added = np.clip(readings[0] + slope * (near - knots[0]), 0.0, max_range)
    extended = model.replace(response_distance_wu=tuple(float(d) for d in np.concatenate([near, knots])),
                             response_reading_wu=tuple(float(r) for r in np.concatenate([added, readings])))
    return extended, (errors[0],) * len(near) + tuple(errors), float(knots[0])


def _finite(errors: dict[str, object]) -> dict[str, object]:
    """Standard errors a model file can hold (NaN: not measured, written as 0 and said in the notes)."""
    out: dict[str, object] = {}
    for key, value in errors.items():
        array = np.nan_to_num(np.asarray(value, dtype=np.float64), nan=0.0, posinf=0.0)
        out[key] = tuple(float(v) for v in array) if array.ndim else float(array)
    return out


def fit_robot(records: Sequence[RobotRecord], arena: Arena, spec: RobotSpec) -> Fit:
    """Both fits of one robot's record (or of several robots' records, pooled): one model."""
    actuators = fit_actuators(records, spec)
    sensors = fit_sensors(records, arena, spec)
    a, s = actuators.model.mean, sensors.model.mean
    model = a.replace(wheel_base_wu=s.wheel_base_wu, response_distance_wu=s.response_distance_wu,
                      response_reading_wu=s.response_reading_wu, noise_sd_wu=s.noise_sd_wu,
                      dead_zone_wu=s.dead_zone_wu, ceiling_wu=s.ceiling_wu,
                      dropout_probability=s.dropout_probability)
    errors = {**actuators.model.standard_error, **sensors.model.standard_error}
    return Fit(RobotModelDistribution(model, errors), {**actuators.residuals, **sensors.residuals},
               {**actuators.rms, **sensors.rms}, {**actuators.samples, **sensors.samples},
               actuators.notes + sensors.notes)
