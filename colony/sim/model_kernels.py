"""The robot model's equations, compiled: one home for what a wheel and a range sensor do.

The model itself, its units and its file are :mod:`colony.sim.robot_model`.

The simulator core (:class:`~colony.sim.swarm.Swarm`), population evaluation and a calibration
fit all run these functions. Models are per robot, packed as arrays (:class:`ModelArrays`), and
a robot's state between steps (its wheels' speeds, the commands still in flight, its step and
reading counters) is a :class:`ModelState`.

Random numbers: noise and dropout of robot i's k-th reading at its s-th sensing come from a
counter-based generator (SplitMix64 of ``key_i`` and a counter, 64 bits per reading, see
:func:`model_readings`), ``key_i`` drawn once per robot from the swarm's seeded
``numpy.random.Generator``. So a seed gives the same run at any thread budget, and the env and
population evaluation, which count alike, give the same readings.

Array layout (N robots, U distinct models; robot i runs model ``index[i]``, so the tables stay
small and in cache however many robots share them):
    index: (N,) int64 each robot's row of the tables.
    actuators: (U, 12) float64, columns :data:`GAIN` (2), :data:`OFFSET` (2), :data:`BAND` (2),
        :data:`ALPHA` (2, ``1 - exp(-dt / lag_s)``, 1 without lag), :data:`LIMIT` (2),
        :data:`LATENCY`, :data:`WHEEL_BASE`.
    sensors: (U, 5) float64, columns :data:`NOISE`, :data:`DEAD_ZONE`, :data:`CEILING`,
        :data:`DROPOUT`, :data:`POINTS` (response table length, 0: identity).
    curve_distance, curve_reading: (U, M) float64 response tables, the first ``POINTS`` used.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from colony.errors import ConfigError
from colony.sim.dispatch import Dispatch
from colony.sim.kernels import arc, move_robot, sense_robot
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel

__all__ = [
    "ModelArrays", "ModelState", "actuator_response", "sensor_response", "wheel_motion",
    "actuate_robot", "model_readings", "ray_reach", "sensor_value", "sensor_mean", "beyond_ceiling",
    "sense_modelled", "move_modelled",
    "GAIN", "OFFSET", "BAND", "ALPHA", "LIMIT", "LATENCY", "WHEEL_BASE", "NOISE", "DEAD_ZONE", "CEILING",
    "DROPOUT", "POINTS",
]

GAIN, OFFSET, BAND, ALPHA, LIMIT = 0, 2, 4, 6, 8
"""First of the (left, right) columns of the actuator array."""
LATENCY, WHEEL_BASE = 10, 11
NOISE, DEAD_ZONE, CEILING, DROPOUT, POINTS = range(5)
"""Columns of the sensor array."""


@dataclass(frozen=True, slots=True)
class ModelArrays:
    """N robots' models as the kernels' arrays (see the module docstring); built by :meth:`pack`."""

    index: np.ndarray
    actuators: np.ndarray
    sensors: np.ndarray
    curve_distance: np.ndarray
    curve_reading: np.ndarray
    models: tuple[RobotModel, ...]

    @classmethod
    def pack(cls, models: RobotModel | Sequence[RobotModel], spec: RobotSpec, count: int) -> ModelArrays:
        """Arrays for ``count`` robots: one model for all, or a sequence of ``count`` models (robot order); each
        model's latency in steps of ``spec.dt`` (:meth:`RobotModel.at_step`, which refuses a period it cannot
        convert)."""
        if isinstance(models, RobotModel):
            models = (models,) * count
        models = tuple(models)
        if len(models) != count or not all(isinstance(m, RobotModel) for m in models):
            raise ConfigError(f"robot_model: give one RobotModel, or a sequence of {count} (one per robot); got "
                              f"{len(models)} items")
        unique = {m: j for j, m in enumerate(dict.fromkeys(models))}
        rows = np.array([unique[m] for m in models], dtype=np.int64)
        table = [m.at_step(spec.dt) for m in unique]  # each distinct model once
        width = max([len(m.response_distance_wu) for m in table] + [1])
        act = np.empty((len(table), 12))
        sens = np.empty((len(table), 5))
        cd = np.zeros((len(table), width))
        cr = np.zeros((len(table), width))
        for j, m in enumerate(table):
            act[j, GAIN:GAIN + 2] = m.wheel_gain
            act[j, OFFSET:OFFSET + 2] = m.wheel_offset_wu_s
            act[j, BAND:BAND + 2] = m.dead_band_wu_s
            act[j, ALPHA:ALPHA + 2] = [1.0 if tau == 0 else -math.expm1(-spec.dt / tau) for tau in m.lag_s]
            act[j, LIMIT:LIMIT + 2] = m.speed_limit_wu_s
            act[j, LATENCY] = m.latency_cycles
            act[j, WHEEL_BASE] = spec.wheel_base if m.wheel_base_wu is None else m.wheel_base_wu
            sens[j] = (m.noise_sd_wu, m.dead_zone_wu, m.ceiling_wu, m.dropout_probability, len(m.response_distance_wu))
            cd[j, :len(m.response_distance_wu)] = m.response_distance_wu
            cr[j, :len(m.response_reading_wu)] = m.response_reading_wu
        return cls(rows, act, sens, cd, cr, tuple(table[j] for j in rows))

    @property
    def count(self) -> int:
        """Number of robots N."""
        return len(self.models)

    @property
    def random(self) -> bool:
        """Whether any robot's readings draw random numbers."""
        used = self.sensors[np.unique(self.index)]
        return bool((used[:, NOISE] > 0).any() or (used[:, DROPOUT] > 0).any())

    @property
    def max_latency(self) -> int:
        """Largest latency of the robots, cycles."""
        return int(self.actuators[np.unique(self.index), LATENCY].max()) if self.count else 0

    def state(self, rng: np.random.Generator | None) -> ModelState:
        """A fresh state: wheels at rest, no command in flight, counters at 0, keys drawn from ``rng``.

        ``rng`` is needed (and drawn from) only when a model is random.

        Raises:
            ConfigError: a model draws noise or dropouts and ``rng`` is None.
        """
        keys = np.zeros(self.count, dtype=np.uint64)
        if self.random:
            if rng is None:
                raise ConfigError("a robot model with sensor noise or dropouts needs a seeded numpy.random.Generator "
                                  "as rng")
            keys = rng.integers(0, 2**64, size=self.count, dtype=np.uint64, endpoint=False)
        return ModelState(np.zeros((self.count, 2)), np.zeros((self.count, max(self.max_latency, 1), 2)),
                          np.zeros((self.count, 2), dtype=np.int64), keys)

    def select(self, rows: slice) -> ModelArrays:
        """The arrays of robots ``rows`` (a world of a vector env)."""
        return ModelArrays(np.ascontiguousarray(self.index[rows]), self.actuators, self.sensors, self.curve_distance,
                           self.curve_reading, self.models[rows])


@dataclass(frozen=True, slots=True)
class ModelState:
    """What N modelled robots carry between steps (arrays changed in place by the kernels).

    Attributes:
        wheels: (N, 2) float64 current wheel speeds, world units/s (the lag's memory).
        queue: (N, L, 2) float64 commands in flight, a ring of the latency's length.
        counts: (N, 2) int64 steps taken and sensings made (the latency ring's and the noise's counters).
        keys: (N,) uint64 each robot's noise key.
    """

    wheels: np.ndarray
    queue: np.ndarray
    counts: np.ndarray
    keys: np.ndarray


# ---- the equations -------------------------------------------------------------------------------------------

@numba.njit(cache=True, inline="always")
def wheel_target(command, gain, offset, band, limit, max_speed):
    """The speed a wheel heads for under ``command``: clipped, dead band, gain, offset, limit.

    Each stage leaves the ideal value untouched (gain 1, offset 0, no band, no limit), bit for bit.
    """
    c = min(max(command, -max_speed), max_speed)
    if abs(c) < band:
        return 0.0
    if gain != 1.0:
        c = c * gain
    if offset != 0.0:
        c = c + offset
    return min(max(c, -limit), limit)


@numba.njit(cache=True, inline="always")
def wheel_lag(previous, target, alpha):
    """First-order response over one step: ``previous + alpha (target - previous)``; alpha 1 is no lag."""
    if alpha == 1.0:
        return target
    return previous + alpha * (target - previous)


@numba.njit(cache=True, inline="always")
def actuate_robot(i, j, left, right, act, wheels, queue, counts, max_speed):
    """Robot i's wheel speeds this step under commands (left, right) and model row j: latency, actuator, lag.

    Updates robot i's state (wheels, queue, counts).
    """
    latency = int(act[j, LATENCY])
    if latency > 0:
        slot = counts[i, 0] % latency
        late_left = queue[i, slot, 0]
        late_right = queue[i, slot, 1]
        queue[i, slot, 0] = left
        queue[i, slot, 1] = right
        left = late_left
        right = late_right
    counts[i, 0] += 1
    tl = wheel_target(left, act[j, GAIN], act[j, OFFSET], act[j, BAND], act[j, LIMIT], max_speed)
    tr = wheel_target(right, act[j, GAIN + 1], act[j, OFFSET + 1], act[j, BAND + 1], act[j, LIMIT + 1], max_speed)
    tl = wheel_lag(wheels[i, 0], tl, act[j, ALPHA])
    tr = wheel_lag(wheels[i, 1], tr, act[j, ALPHA + 1])
    wheels[i, 0] = tl
    wheels[i, 1] = tr
    return tl, tr


@numba.njit(cache=True, inline="always")
def _curve(d, xs, ys, points):
    """Piecewise-linear interpolation through the first ``points`` of (xs, ys), flat beyond the ends."""
    if points == 0:
        return d
    if d <= xs[0]:
        return ys[0]
    last = points - 1
    if d >= xs[last]:
        return ys[last]
    j = 1
    while xs[j] < d:
        j += 1
    f = (d - xs[j - 1]) / (xs[j] - xs[j - 1])
    return ys[j - 1] + f * (ys[j] - ys[j - 1])


@numba.njit(cache=True, inline="always")
def beyond_ceiling(d, ceiling):
    """Whether a true distance reads as nothing seen; compared in float32, as readings are kept."""
    return np.float32(d) >= np.float32(ceiling)


@numba.njit(cache=True, inline="always")
def sensor_mean(d, dead_zone, xs, ys, points):
    """The response to a true distance ``d`` seen by the sensor: dead zone, then the response curve."""
    if dead_zone > 0.0 and d < dead_zone:
        d = dead_zone
    return _curve(d, xs, ys, points)


@numba.njit(cache=True, inline="always")
def sensor_value(d, noise, dead_zone, ceiling, dropout, xs, ys, points, max_range, z, u):
    """One reading of a true distance ``d``, given a standard normal ``z`` (noise) and a uniform ``u`` (dropout)."""
    if beyond_ceiling(d, ceiling) or (dropout > 0.0 and u < dropout):
        return max_range
    r = sensor_mean(d, dead_zone, xs, ys, points)
    if noise > 0.0:
        r = r + noise * z
    return min(max(r, 0.0), max_range)


@numba.njit(cache=True, inline="always")
def ray_reach(j, sens, max_t, cell_size):
    """How far the rays of a robot of model row j need to go, cells: to its ceiling when that is nearer than ``max_t``.

    A ray stopped there reads at least the ceiling, as one cast further would, so the readings agree.
    """
    reach = sens[j, CEILING] / cell_size
    return reach if reach < max_t else max_t


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


_LOW32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)


@numba.njit(cache=True, inline="always")
def _bits(key, counter):
    """SplitMix64 of ``key`` and ``counter`` (uint64): 64 well-mixed bits."""
    z = key + (counter + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@numba.njit(cache=True, inline="always")
def normal_quantile(p):
    """The standard normal quantile of p in (0, 1) (Acklam's rational approximation, relative error < 1.2e-9)."""
    if p < 0.02425 or p > 0.97575:
        q = math.sqrt(-2.0 * math.log(p if p < 0.5 else 1.0 - p))
        x = ((((((-7.784894002430293e-03 * q - 3.223964580411365e-01) * q - 2.400758277161838e+00) * q
                - 2.549732539343734e+00) * q + 4.374664141464968e+00) * q + 2.938163982698783e+00)
             / ((((7.784695709041462e-03 * q + 3.224671290700398e-01) * q + 2.445134137142996e+00) * q
                 + 3.754408661907416e+00) * q + 1.0))
        return x if p < 0.5 else -x
    q = p - 0.5
    r = q * q
    return ((((((-3.969683028665376e+01 * r + 2.209460984245205e+02) * r - 2.759285104469687e+02) * r
               + 1.383577518672690e+02) * r - 3.066479806614716e+01) * r + 2.506628277459239e+00) * q
            / (((((-5.447609879822406e+01 * r + 1.615858368580409e+02) * r - 1.556989798598866e+02) * r
                 + 6.680131188771972e+01) * r - 1.328068155288572e+01) * r + 1.0))


@numba.njit(cache=True, inline="always")
def model_readings(i, j, out, sens, curve_d, curve_r, keys, counts, max_range):
    """Turn robot i's true distances in ``out[i]`` (float32, world units) into readings of model row j.

    Reading k of sensing s draws 64 bits at counter ``s S + k``: the high 32 give its noise (a
    normal by the quantile of a uniform), the low 32 the uniform its dropout is decided by.
    """
    sensors = out.shape[1]
    noise = sens[j, NOISE]
    dropout = sens[j, DROPOUT]
    ceiling = sens[j, CEILING]
    dead_zone = sens[j, DEAD_ZONE]
    points = int(sens[j, POINTS])
    random = noise > 0.0 or dropout > 0.0
    base = np.uint64(counts[i, 1]) * np.uint64(sensors)
    key = keys[i]
    for k in range(sensors):
        d = np.float64(out[i, k])
        if beyond_ceiling(d, ceiling):
            out[i, k] = max_range
            continue
        bits = _bits(key, base + np.uint64(k)) if random else np.uint64(0)
        if dropout > 0.0 and (np.float64(bits & _LOW32) + 0.5) * (1.0 / 4294967296.0) < dropout:
            out[i, k] = max_range
            continue
        r = sensor_mean(d, dead_zone, curve_d[j], curve_r[j], points)
        if noise > 0.0:
            r = r + noise * normal_quantile((np.float64(bits >> _S32) + 0.5) * (1.0 / 4294967296.0))
        out[i, k] = min(max(r, 0.0), max_range)
    counts[i, 1] += 1


# ---- the core's drivers (serial and parallel, each a function of its own) -------------------------------------

_serial = numba.njit(cache=True, nogil=True)
_parallel = numba.njit(cache=True, nogil=True, parallel=True)


@_serial
def _sense_serial(solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, index, sens, cd, cr, keys, counts,
                 out):
    for i in range(poses.shape[0]):
        j = index[i]
        sense_robot(solid, cell_size, poses, i, cos_a, sin_a, ray_reach(j, sens, max_t, cell_size), radius, robots,
                    out)
        model_readings(i, j, out, sens, cd, cr, keys, counts, max_t * cell_size)


@_parallel
def _sense_parallel(solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, index, sens, cd, cr, keys, counts,
                 out):
    for i in numba.prange(poses.shape[0]):
        j = index[i]
        sense_robot(solid, cell_size, poses, i, cos_a, sin_a, ray_reach(j, sens, max_t, cell_size), radius, robots,
                    out)
        model_readings(i, j, out, sens, cd, cr, keys, counts, max_t * cell_size)


@numba.njit(cache=True, inline="always")
def _move_one(solid, cell_size, poses, actions, i, j, act, wheels, queue, counts, dt, max_speed, new_poses,
              travelled):
    left, right = actuate_robot(i, j, actions[i, 0], actions[i, 1], act, wheels, queue, counts, max_speed)
    nx, ny, nh, d, _ = move_robot(solid, cell_size, poses[i, 0], poses[i, 1], poses[i, 2], left, right,
                                  act[j, WHEEL_BASE], dt, max_speed)
    new_poses[i, 0] = nx
    new_poses[i, 1] = ny
    new_poses[i, 2] = nh
    travelled[i] = d


@_serial
def _move_serial(solid, cell_size, poses, actions, index, act, wheels, queue, counts, dt, max_speed, new_poses,
                travelled):
    for i in range(poses.shape[0]):
        _move_one(solid, cell_size, poses, actions, i, index[i], act, wheels, queue, counts, dt, max_speed, new_poses,
                  travelled)


@_parallel
def _move_parallel(solid, cell_size, poses, actions, index, act, wheels, queue, counts, dt, max_speed, new_poses,
                travelled):
    for i in numba.prange(poses.shape[0]):
        _move_one(solid, cell_size, poses, actions, i, index[i], act, wheels, queue, counts, dt, max_speed, new_poses,
                  travelled)


_SENSE = Dispatch(_sense_serial, _sense_parallel)
_MOVE = Dispatch(_move_serial, _move_parallel)


def sense_modelled(solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, arrays: ModelArrays,
                   state: ModelState, out) -> None:
    """:func:`colony.sim.kernels.sense` followed by each robot's sensor model, in one pass."""
    _SENSE(len(poses), solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, arrays.index, arrays.sensors,
           arrays.curve_distance, arrays.curve_reading, state.keys, state.counts, out)


def move_modelled(solid, cell_size, poses, actions, arrays: ModelArrays, state: ModelState, dt, max_speed, new_poses,
                  travelled) -> None:
    """:func:`colony.sim.kernels.move` through each robot's actuators and effective wheel base."""
    _MOVE(len(poses), solid, cell_size, poses, actions, arrays.index, arrays.actuators, state.wheels, state.queue,
          state.counts,
          dt, max_speed, new_poses, travelled)


# ---- batch forward functions (a calibration fit's model of the robot) -----------------------------------------

@numba.njit(cache=True)
def _actuate_sequence(commands, act, wheels, queue, counts, max_speed, out):
    for t in range(commands.shape[0]):
        left, right = actuate_robot(0, 0, commands[t, 0], commands[t, 1], act, wheels, queue, counts, max_speed)
        out[t, 0] = left
        out[t, 1] = right


def actuator_response(model: RobotModel, commands: np.ndarray, spec: RobotSpec | None = None) -> np.ndarray:
    """(T, 2) wheel speeds, world units/s, of a robot at rest given (T, 2) commands, one per step of ``spec.dt``."""
    spec = spec if spec is not None else RobotSpec()
    commands = np.ascontiguousarray(commands, dtype=np.float64)
    if commands.ndim != 2 or commands.shape[1] != 2:
        raise ConfigError(f"commands must have shape (T, 2) for left, right wheel speeds; got {commands.shape}")
    arrays = ModelArrays.pack(model.replace(noise_sd_wu=0.0, dropout_probability=0.0), spec, 1)  # wheels only
    state = arrays.state(None)
    out = np.empty_like(commands)
    _actuate_sequence(commands, arrays.actuators, state.wheels, state.queue, state.counts, float(spec.max_wheel_speed),
                      out)
    return out


@numba.njit(cache=True)
def _sense_many(d, z, u, sens, xs, ys, max_range, out):
    points = int(sens[0, POINTS])
    for j in range(d.shape[0]):
        out[j] = sensor_value(d[j], sens[0, NOISE], sens[0, DEAD_ZONE], sens[0, CEILING], sens[0, DROPOUT], xs, ys,
                              points, max_range, z[j], u[j])


def sensor_response(model: RobotModel, distances: np.ndarray, spec: RobotSpec | None = None,
                    rng: np.random.Generator | None = None) -> np.ndarray:
    """Readings (float64, world units, ``distances``' shape) of true distances (world units, capped at ``max_range``).

    Without ``rng`` no noise and no dropout (the mean response: curve, dead zone, ceiling); with it,
    both drawn from ``rng``.
    """
    spec = spec if spec is not None else RobotSpec()
    d = np.asarray(distances, dtype=np.float64)
    flat = np.ascontiguousarray(np.minimum(d, spec.max_range).ravel())
    arrays = ModelArrays.pack(model.replace() if rng is not None else model.replace(noise_sd_wu=0.0,
                                                                                     dropout_probability=0.0), spec, 1)
    z = rng.standard_normal(flat.shape) if rng is not None else np.zeros_like(flat)
    u = rng.random(flat.shape) if rng is not None else np.ones_like(flat)
    out = np.empty_like(flat)
    _sense_many(flat, z, u, arrays.sensors, arrays.curve_distance[0], arrays.curve_reading[0], float(spec.max_range),
                out)
    return out.reshape(d.shape)


@numba.njit(cache=True)
def _arcs(x, y, h, wheels, wheel_base, dt, out):
    for t in range(wheels.shape[0]):
        x, y, h, _ = arc(x, y, h, wheels[t, 0], wheels[t, 1], wheel_base, dt)
        out[t, 0] = x
        out[t, 1] = y
        out[t, 2] = h


def wheel_motion(model: RobotModel, commands: np.ndarray, spec: RobotSpec | None = None,
                 start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(T, 3) poses (x, y world units, heading radians) after each of (T, 2) commands, in open space.

    The actuators (:func:`actuator_response`) and the core's exact arc over the effective wheel base.
    """
    spec = spec if spec is not None else RobotSpec()
    wheels = actuator_response(model, commands, spec)
    base = spec.wheel_base if model.wheel_base_wu is None else model.wheel_base_wu
    clipped = np.clip(wheels, -spec.max_wheel_speed, spec.max_wheel_speed)
    out = np.empty((len(wheels), 3))
    _arcs(float(start[0]), float(start[1]), float(start[2]), np.ascontiguousarray(clipped), float(base),
          float(spec.dt), out)
    return out
