"""The compiled loops of population evaluation (:mod:`colony.learning.population`): whole runs in one call.

Each loop has a serial and a parallel driver, each a function of its own (numba's disk cache
keys an entry by function, not by options); :mod:`colony.sim.dispatch` chooses between them. A
robot's sensing, motion and collision are the core's per-robot functions
(:mod:`colony.sim.kernels`), so it moves exactly as under the env; the loops add the controller's
compiled twin between them and tally each robot's behaviour (cells, turning, stuck steps,
Floreano's term).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types

from colony.control.twin import FUNCTION_TYPE
from colony.sim.kernels import hold_back, move_robot, robot_blocked, sense_robot
from colony.sim.model_kernels import WHEEL_BASE, actuate_robot, model_readings, ray_reach

__all__ = ["floreano_term", "RUN", "MODEL",
           "TALLY", "CELLS", "TURNING", "STUCK_STEPS", "FIRST_STUCK", "FLOREANO", "CONFINED",
           "independent_serial", "independent_parallel", "interacting_serial", "interacting_parallel", "confined",
           "entry"]

# Kernel arguments: body = (solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt,
# max_speed), the world and robot; twin, the controllers' compiled act; params (P, K), one row per
# controller. Each kernel has a serial and a parallel driver, each a function of its own (numba's
# disk cache keys by function, not by options); the serial ones run on a one-thread budget.
# ``ring`` keeps each robot's last ``window + 1`` positions (or all of a shorter run's), ``visited``
# one byte per grid cell and robot, ``tally`` the per-robot sums of the columns below.
BODY = types.Tuple((types.boolean[:, ::1], types.float64, types.float64[::1], types.float64[::1], types.float64,
                     types.float64, types.float64, types.float64, types.float64))
MODEL = types.Tuple((types.boolean, types.int64[::1], types.float64[:, ::1], types.float64[:, ::1],
                     types.float64[:, ::1], types.float64[:, ::1], types.float64[:, ::1], types.float64[:, :, ::1],
                     types.int64[:, ::1], types.uint64[::1]))
"""The robots' models (:mod:`colony.sim.model_kernels`): modelled (False: the ideal robot, untouched),
each robot's model row, the actuator, sensor and curve tables, and the state: wheels, queue, counts, keys."""
RUN = (BODY, MODEL, FUNCTION_TYPE, types.float64[:, ::1], types.int64[::1], types.float64[:, ::1], types.int64,
        types.float32[:, ::1], types.float64[:, ::1], types.float64[:, :, ::1], types.uint8[:, ::1],
        types.float64[:, ::1], types.float64[::1], types.int64[::1])
"""Argument types of the drivers: body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited,
tally, distance, refused."""
CELLS, TURNING, STUCK_STEPS, FIRST_STUCK, FLOREANO, CONFINED = range(6)
"""Columns of ``tally``: cells visited, summed |heading change|, steps stuck, first step stuck, summed Floreano
term, and 1.0 while the robot is stuck at its latest pose (the stuck test's memory)."""
TALLY = 6
_serial = numba.njit(cache=True, nogil=True)
_parallel = numba.njit(cache=True, nogil=True, parallel=True)


@numba.njit(cache=True, inline="always")
def floreano_term(left, right, nearest, max_speed, max_range):
    """Floreano and Mondada's per-step fitness ``V (1 - sqrt(dv)) (1 - i)`` of one robot.

    ``V = (left + right) / (2 max_speed)`` (clipped wheel speeds; backwards counts against),
    ``dv = |left - right| / (2 max_speed)`` and ``i = 1 - nearest / max_range``, the nearest
    range reading as a proximity in [0, 1]. Rewards driving fast, straight and away from walls.
    """
    left = min(max(left, -max_speed), max_speed)
    right = min(max(right, -max_speed), max_speed)
    v = (left + right) / (2.0 * max_speed)
    dv = abs(left - right) / (2.0 * max_speed)
    proximity = 1.0 - min(max(nearest / max_range, 0.0), 1.0)
    return v * (1.0 - math.sqrt(dv)) * (1.0 - proximity)


@numba.njit(cache=True, inline="always")
def _nearest(obs, i):
    best = obs[i, 0]
    for k in range(1, obs.shape[1]):
        if obs[i, k] < best:
            best = obs[i, k]
    return np.float64(best)


@numba.njit(cache=True, inline="always")
def _visit(i, x, y, cell_size, cols, visited, tally):
    """Mark the cell of (x, y) visited by robot i, counting it the first time."""
    cell = int(math.floor(y / cell_size)) * cols + int(math.floor(x / cell_size))
    if visited[i, cell] == 0:
        visited[i, cell] = 1
        tally[i, CELLS] += 1.0


@numba.njit(cache=True, inline="always")
def _record(i, p, x, y, old_heading, heading, cell_size, cols, ring, visited, tally):
    """Robot i reached pose index p at (x, y, heading): ring, cells, turning, and the stuck test at p."""
    keep = ring.shape[1]
    slot = p % keep
    ring[i, slot, 0] = x
    ring[i, slot, 1] = y
    _visit(i, x, y, cell_size, cols, visited, tally)
    turn = heading - old_heading
    tally[i, TURNING] += abs(math.atan2(math.sin(turn), math.cos(turn)))
    window = keep - 1
    if p >= window:
        # Stuck at p: every pose of the last ``window`` steps lies within a cell of this one
        # (squared distances, as Trajectory.stuck_steps compares them). A robot stuck at p - 1
        # that has not moved since is stuck at p: its window lost a pose and gained a copy of
        # one it had. Otherwise the poses are scanned back from p; a moving robot leaves the
        # cell within a few steps, so the scan mostly stops early.
        previous = slot - 1 if slot > 0 else keep - 1
        confined = tally[i, CONFINED] == 1.0 and ring[i, previous, 0] == x and ring[i, previous, 1] == y
        if not confined:
            confined = True
            limit = cell_size * cell_size
            other = slot
            for _ in range(window):
                other = other - 1 if other > 0 else keep - 1
                dx = ring[i, other, 0] - x
                dy = ring[i, other, 1] - y
                if not dx * dx + dy * dy < limit:
                    confined = False
                    break
        tally[i, CONFINED] = 1.0 if confined else 0.0
        if confined:
            tally[i, STUCK_STEPS] += 1.0
            if tally[i, FIRST_STUCK] < 0.0:
                tally[i, FIRST_STUCK] = p


@numba.njit(cache=True, inline="always")
def _run_robot(i, body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
               refused):
    """Robot i through all steps, in place on poses (robots that do not interact)."""
    solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt, max_speed = body
    modelled, index, act, sens, curve_d, curve_r, wheels, queue, counts, keys = model
    reach = max_t
    j = index[i] if modelled else 0
    if modelled:
        wheel_base = act[j, WHEEL_BASE]
        reach = ray_reach(j, sens, max_t, cell_size)
    cols = solid.shape[1]
    max_range = max_t * cell_size
    row = params[owner[i]]
    dist = 0.0
    count = 0
    ring[i, 0, 0] = poses[i, 0]
    ring[i, 0, 1] = poses[i, 1]
    _visit(i, poses[i, 0], poses[i, 1], cell_size, cols, visited, tally)
    for t in range(steps):
        sense_robot(solid, cell_size, poses, i, cos_a, sin_a, reach, radius, False, obs)
        if modelled:
            model_readings(i, j, obs, sens, curve_d, curve_r, keys, counts, max_range)
        left, right = twin(row, obs, np.int64(i), scratch[i])
        tally[i, FLOREANO] += floreano_term(left, right, _nearest(obs, i), max_speed, max_range)
        if modelled:
            left, right = actuate_robot(i, j, left, right, act, wheels, queue, counts, max_speed)
        old = poses[i, 2]
        x, y, h, d, no = move_robot(
            solid, cell_size, poses[i, 0], poses[i, 1], poses[i, 2], left, right, wheel_base, dt, max_speed
        )
        poses[i, 0] = x
        poses[i, 1] = y
        poses[i, 2] = h
        dist += d
        if no:
            count += 1
        _record(i, t + 1, x, y, old, h, cell_size, cols, ring, visited, tally)
    distance[i] = dist
    refused[i] = count


@_serial
def independent_serial(body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                       refused):
    for i in range(poses.shape[0]):
        _run_robot(i, body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                   refused)


@_parallel
def independent_parallel(body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                         refused):
    """Each thread runs whole robots through all steps."""
    for i in numba.prange(poses.shape[0]):
        _run_robot(i, body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                   refused)


# The interacting loop's per-robot phases are compiled as calls, not inlined: its step is
# dominated by the O(N^2) pair tests anyway, and it builds in half the time.
@numba.njit(cache=True)
def _propose(i, body, model, twin, params, owner, poses, obs, scratch, new, travelled, held, tally):
    """Robot i senses every disc, acts and moves into ``new``; ``held``: its move was refused by a cell."""
    solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt, max_speed = body
    modelled, index, act, sens, curve_d, curve_r, wheels, queue, counts, keys = model
    j = index[i] if modelled else 0
    sense_robot(solid, cell_size, poses, i, cos_a, sin_a, ray_reach(j, sens, max_t, cell_size) if modelled else max_t,
                radius, True, obs)
    if modelled:
        model_readings(i, j, obs, sens, curve_d, curve_r, keys, counts, max_t * cell_size)
    left, right = twin(params[owner[i]], obs, np.int64(i), scratch[i])
    tally[i, FLOREANO] += floreano_term(left, right, _nearest(obs, i), max_speed, max_t * cell_size)
    if modelled:
        left, right = actuate_robot(i, j, left, right, act, wheels, queue, counts, max_speed)
        wheel_base = act[j, WHEEL_BASE]
    x, y, h, d, no = move_robot(
        solid, cell_size, poses[i, 0], poses[i, 1], poses[i, 2], left, right, wheel_base, dt, max_speed
    )
    new[i, 0] = x
    new[i, 1] = y
    new[i, 2] = h
    travelled[i] = d
    held[i] = no


@numba.njit(cache=True)
def _judge(i, poses, new, travelled, limit, blocked):
    blocked[i] = robot_blocked(poses, new, travelled, i, limit)


@numba.njit(cache=True)
def _settle(i, t, body, poses, new, travelled, held, blocked, ring, visited, tally, distance, refused):
    """Robot i's move, undone if it was blocked by a disc, becomes its pose; its tallies and ring follow."""
    hold_back(poses, new, travelled, blocked, i)
    if blocked[i]:
        held[i] = True
    old = poses[i, 2]
    poses[i, 0] = new[i, 0]
    poses[i, 1] = new[i, 1]
    poses[i, 2] = new[i, 2]
    distance[i] += travelled[i]
    if held[i]:
        refused[i] += 1
    _record(i, t + 1, poses[i, 0], poses[i, 1], old, poses[i, 2], body[1], body[0].shape[1], ring, visited, tally)


@numba.njit(cache=True, inline="always")
def _interacting_start(body, poses, ring, visited, tally):
    """Scratch arrays (new, travelled, held, blocked) and the disc limit; the start in the ring and cells."""
    n = poses.shape[0]
    for i in range(n):
        ring[i, 0, 0] = poses[i, 0]
        ring[i, 0, 1] = poses[i, 1]
        _visit(i, poses[i, 0], poses[i, 1], body[1], body[0].shape[1], visited, tally)
    scratch = (np.empty_like(poses), np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_))
    return scratch, 4.0 * body[5] * body[5]


# Two passes as in kernels.block_robots: every robot is judged on the same new poses.
@_serial
def interacting_serial(body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                        refused):
    (new, travelled, held, blocked), limit = _interacting_start(body, poses, ring, visited, tally)
    for t in range(steps):
        for i in range(poses.shape[0]):
            _propose(i, body, model, twin, params, owner, poses, obs, scratch, new, travelled, held, tally)
        for i in range(poses.shape[0]):
            _judge(i, poses, new, travelled, limit, blocked)
        for i in range(poses.shape[0]):
            _settle(i, t, body, poses, new, travelled, held, blocked, ring, visited, tally, distance, refused)


@_parallel
def interacting_parallel(body, model, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                          refused):
    """All robots sense and move, then moves into a disc are undone; the threads meet after each phase."""
    (new, travelled, held, blocked), limit = _interacting_start(body, poses, ring, visited, tally)
    for t in range(steps):
        for i in numba.prange(poses.shape[0]):
            _propose(i, body, model, twin, params, owner, poses, obs, scratch, new, travelled, held, tally)
        for i in numba.prange(poses.shape[0]):
            _judge(i, poses, new, travelled, limit, blocked)
        for i in numba.prange(poses.shape[0]):
            _settle(i, t, body, poses, new, travelled, held, blocked, ring, visited, tally, distance, refused)


@numba.njit(cache=True, inline="always")
def _confine(i, ring, final, count, cell_size, stuck):
    """stuck[i]: every pose in the first ``count`` slots of robot i's ``ring`` lies within a cell of slot ``final``."""
    confined = True
    for s in range(count):
        if not math.hypot(ring[i, s, 0] - ring[i, final, 0], ring[i, s, 1] - ring[i, final, 1]) < cell_size:
            confined = False
            break
    stuck[i] = confined


@_serial
def confined(ring, final, count, cell_size, stuck):
    for i in range(ring.shape[0]):
        _confine(i, ring, final, count, cell_size, stuck)


def entry(driver):
    """``driver`` compiled (or loaded from the disk cache) for :data:`RUN`, its twin a first-class function.

    Declared, not inferred: passed a dispatcher, numba would compile (and cache) the loop anew for
    every twin; typed as a function of the twin's signature, one compilation serves them all.
    """
    if RUN not in driver.overloads:
        driver.compile(RUN)
    return driver.get_overload(RUN)
