"""Compiled kernels of the simulator core: ray casting, arc motion, collision.

These are the only implementation of the robots' physics. They work on plain arrays
(poses (N, 3) float64 ``x, y, heading`` in world units and radians; actions (N, 2)
wheel speeds) so that :mod:`colony.sim.swarm` can batch any number of robots. Each kernel
has a serial and a ``parallel`` (prange over robots) compilation, each from a function of its
own; :mod:`colony.sim.dispatch` says which runs (serial for small swarms and one-thread budgets,
else parallel in small chunks). The per-robot steps
(:func:`sense_robot`, :func:`move_robot`, :func:`robot_blocked`) are compiled functions of
their own, so other compiled loops (:mod:`colony.learning.population`) run the same physics.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from colony.sim.dispatch import PARALLEL_THRESHOLD, Dispatch

__all__ = [
    "PARALLEL_THRESHOLD",
    "cast_ray", "sense", "move", "block_robots", "sense_robot", "move_robot", "arc", "robot_blocked", "hold_back",
    "sensor_directions",
]

_BIG = 1.0e300


@numba.njit(cache=True, inline="always")
def _blocked(solid, ix, iy):
    """True for a solid cell or one outside the grid."""
    rows, cols = solid.shape
    return ix < 0 or iy < 0 or ix >= cols or iy >= rows or solid[iy, ix]


@numba.njit(cache=True, inline="always")
def cast_ray(solid, ox, oy, dx, dy, max_t):
    """Distance from (ox, oy) along the unit direction (dx, dy) to the first solid cell.

    Exact grid traversal (Amanatides & Woo, 1987) in cell units; returns ``max_t`` when no
    solid cell starts closer. A ray that starts in a solid cell or outside returns 0. The
    grid's outer ring must be solid (every :class:`~colony.sim.world.World` has one).
    """
    ix = int(math.floor(ox))
    iy = int(math.floor(oy))
    if _blocked(solid, ix, iy):
        return 0.0
    if dx > 0.0:
        step_x = 1
        t_max_x = (ix + 1 - ox) / dx
        t_delta_x = 1.0 / dx
    elif dx < 0.0:
        step_x = -1
        t_max_x = (ix - ox) / dx
        t_delta_x = -1.0 / dx
    else:
        step_x = 0
        t_max_x = _BIG
        t_delta_x = _BIG
    if dy > 0.0:
        step_y = 1
        t_max_y = (iy + 1 - oy) / dy
        t_delta_y = 1.0 / dy
    elif dy < 0.0:
        step_y = -1
        t_max_y = (iy - oy) / dy
        t_delta_y = -1.0 / dy
    else:
        step_y = 0
        t_max_y = _BIG
        t_delta_y = _BIG
    while True:
        if t_max_x < t_max_y:
            t = t_max_x
            ix += step_x
            t_max_x += t_delta_x
        elif t_max_y < t_max_x:
            t = t_max_y
            iy += step_y
            t_max_y += t_delta_y
        else:
            # The ray meets a cell corner exactly: it is stopped there if either cell it
            # passes between is solid, so nothing slips diagonally through a corner.
            t = t_max_x
            if t >= max_t:
                return max_t
            if solid[iy, ix + step_x] or solid[iy + step_y, ix]:
                return t
            ix += step_x
            iy += step_y
            t_max_x += t_delta_x
            t_max_y += t_delta_y
        if t >= max_t:
            return max_t
        # No bounds check: a World's border is solid, so the walk stops before leaving the grid.
        if solid[iy, ix]:
            return t


@numba.njit(cache=True, inline="always")
def _ray_disc(ox, oy, dx, dy, cx, cy, radius):
    """Distance along a unit ray to a disc's boundary, or _BIG when the ray misses it."""
    px = cx - ox
    py = cy - oy
    b = px * dx + py * dy
    c = px * px + py * py - radius * radius
    if c <= 0.0:
        return 0.0
    if b <= 0.0:
        return _BIG
    disc = b * b - c
    if disc < 0.0:
        return _BIG
    return b - math.sqrt(disc)


@numba.njit(cache=True, inline="always")
def sensor_reading(solid, cell_size, poses, i, ch, sh, cos_k, sin_k, max_t, radius, robots):
    """One reading of robot i, world units: heading (cos ``ch``, sin ``sh``) turned by the sensor's offset."""
    # Sensor direction = heading rotated by the sensor's fixed offset.
    dx = ch * cos_k - sh * sin_k
    dy = sh * cos_k + ch * sin_k
    # Rotation leaves ~1e-16 where an axis-aligned ray should have exactly 0.
    if abs(dx) < 1e-12:
        dx = 0.0
    if abs(dy) < 1e-12:
        dy = 0.0
    # Cell coordinates divide by cell_size exactly as World.is_free does, so both agree on a cell.
    t = abs(cast_ray(solid, poses[i, 0] / cell_size, poses[i, 1] / cell_size, dx, dy, max_t)) * cell_size
    if robots:
        for j in range(poses.shape[0]):
            if j != i:
                hit = _ray_disc(poses[i, 0], poses[i, 1], dx, dy, poses[j, 0], poses[j, 1], radius)
                if hit < t:
                    t = hit
    return t


@numba.njit(cache=True)
def sensor_directions(angles):
    """(cos, sin) of the sensor angles, computed here so that every caller gets the same bits."""
    return np.cos(angles), np.sin(angles)


@numba.njit(cache=True, inline="always")
def sense_robot(solid, cell_size, poses, i, cos_a, sin_a, max_t, radius, robots, out):
    """Fill ``out[i]`` with robot i's readings; ``cos_a, sin_a`` of the sensor angles, ``max_t`` in cells."""
    ch = math.cos(poses[i, 2])
    sh = math.sin(poses[i, 2])
    for k in range(cos_a.shape[0]):
        out[i, k] = sensor_reading(solid, cell_size, poses, i, ch, sh, cos_a[k], sin_a[k], max_t, radius, robots)


@numba.njit(cache=True, inline="always")
def arc(x, y, heading, left, right, wheel_base, dt):
    """The exact arc of one step at wheel speeds (left, right) from (x, y, heading), in open space.

    Returns ``(x, y, heading, chord)``, the heading wrapped to [-pi, pi] and ``chord`` the signed
    straight-line length of the step.
    """
    v = 0.5 * (left + right)
    omega = (right - left) / wheel_base
    half = 0.5 * omega * dt
    # Exact arc: the chord of length v*dt*sin(h)/h points along heading + h, h = omega*dt/2.
    sinc = math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0
    chord = v * dt * sinc
    direction = heading + half
    nx = x + chord * math.cos(direction)
    ny = y + chord * math.sin(direction)
    new_heading = heading + 2.0 * half
    new_heading = math.atan2(math.sin(new_heading), math.cos(new_heading))
    return nx, ny, new_heading, chord


@numba.njit(cache=True, inline="always")
def move_robot(solid, cell_size, x, y, heading, left, right, wheel_base, dt, max_speed):
    """One step of a robot at (x, y, heading) under clipped wheel speeds.

    Returns ``(x, y, heading, travelled, refused)``: a refused move (into or across a solid
    cell) keeps the position, still turns, and travels 0.
    """
    left = min(max(left, -max_speed), max_speed)
    right = min(max(right, -max_speed), max_speed)
    nx, ny, new_heading, chord = arc(x, y, heading, left, right, wheel_base, dt)
    v = 0.5 * (left + right)
    ok = True
    length = abs(chord)
    if length > 0.0:
        if _blocked(solid, int(math.floor(nx / cell_size)), int(math.floor(ny / cell_size))):
            ok = False
        else:
            # The straight segment to the next position must not cross a solid cell.
            ux = (nx - x) / length
            uy = (ny - y) / length
            reach = length / cell_size
            if cast_ray(solid, x / cell_size, y / cell_size, ux, uy, reach) < reach:
                ok = False
    if ok:
        return nx, ny, new_heading, abs(v) * dt, False
    return x, y, new_heading, 0.0, True


@numba.njit(cache=True, inline="always")
def robot_blocked(poses, new_poses, travelled, i, limit):
    """True when robot i's move brings its disc closer than ``sqrt(limit)`` to another's, old or new."""
    if travelled[i] == 0.0:
        return False
    px = new_poses[i, 0]
    py = new_poses[i, 1]
    for j in range(poses.shape[0]):
        if j == i:
            continue
        before = (poses[i, 0] - poses[j, 0]) ** 2 + (poses[i, 1] - poses[j, 1]) ** 2
        to_old = (px - poses[j, 0]) ** 2 + (py - poses[j, 1]) ** 2
        to_new = (px - new_poses[j, 0]) ** 2 + (py - new_poses[j, 1]) ** 2
        if (to_old < limit and to_old < before) or (to_new < limit and to_new < before):
            return True
    return False


# Every kernel has a serial and a parallel compilation, each its own Python function: numba's disk
# cache keys an entry by function and signature, not by options, so two dispatchers made from one
# function would load whichever of the two was saved last. Drivers stay this thin so that the
# per-robot steps above remain the one copy of the physics.
_serial = numba.njit(cache=True, nogil=True)
_parallel = numba.njit(cache=True, nogil=True, parallel=True)


@_serial
def _sense_serial(solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, out):
    for i in range(poses.shape[0]):
        sense_robot(solid, cell_size, poses, i, cos_a, sin_a, max_t, radius, robots, out)


@_parallel
def _sense_parallel(solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, out):
    for i in numba.prange(poses.shape[0]):
        sense_robot(solid, cell_size, poses, i, cos_a, sin_a, max_t, radius, robots, out)


@numba.njit(cache=True, inline="always")
def _move_one(solid, cell_size, poses, actions, i, wheel_base, dt, max_speed, new_poses, travelled):
    nx, ny, nh, d, _ = move_robot(
        solid, cell_size, poses[i, 0], poses[i, 1], poses[i, 2], actions[i, 0], actions[i, 1],
        wheel_base, dt, max_speed,
    )
    new_poses[i, 0] = nx
    new_poses[i, 1] = ny
    new_poses[i, 2] = nh
    travelled[i] = d


@_serial
def _move_serial(solid, cell_size, poses, actions, wheel_base, dt, max_speed, new_poses, travelled):
    for i in range(poses.shape[0]):
        _move_one(solid, cell_size, poses, actions, i, wheel_base, dt, max_speed, new_poses, travelled)


@_parallel
def _move_parallel(solid, cell_size, poses, actions, wheel_base, dt, max_speed, new_poses, travelled):
    for i in numba.prange(poses.shape[0]):
        _move_one(solid, cell_size, poses, actions, i, wheel_base, dt, max_speed, new_poses, travelled)


@numba.njit(cache=True, inline="always")
def hold_back(poses, new_poses, travelled, blocked, i):
    """Robot i, if ``blocked``, keeps its old position and travels 0 this step (its new heading stands)."""
    if blocked[i]:
        new_poses[i, 0] = poses[i, 0]
        new_poses[i, 1] = poses[i, 1]
        travelled[i] = 0.0


# Blocking is two passes, so that every robot is judged on the same new poses (order-independent).
@_serial
def _block_serial(poses, new_poses, travelled, limit, blocked):
    for i in range(poses.shape[0]):
        blocked[i] = robot_blocked(poses, new_poses, travelled, i, limit)
    for i in range(poses.shape[0]):
        hold_back(poses, new_poses, travelled, blocked, i)


@_parallel
def _block_parallel(poses, new_poses, travelled, limit, blocked):
    for i in numba.prange(poses.shape[0]):
        blocked[i] = robot_blocked(poses, new_poses, travelled, i, limit)
    for i in numba.prange(poses.shape[0]):
        hold_back(poses, new_poses, travelled, blocked, i)


_SENSE = Dispatch(_sense_serial, _sense_parallel)
_MOVE = Dispatch(_move_serial, _move_parallel)
_BLOCK = Dispatch(_block_serial, _block_parallel)


def sense(solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, out):
    """Fill ``out`` (N, S) with range readings; ``cos_a, sin_a`` of the sensor angles, ``max_t`` in cells;
    ``robots`` makes other discs visible."""
    _SENSE(len(poses), solid, cell_size, poses, cos_a, sin_a, max_t, radius, robots, out)


def move(solid, cell_size, poses, actions, wheel_base, dt, max_speed, new_poses, travelled):
    """Fill ``new_poses`` (N, 3) and ``travelled`` (N,) from one step of clipped wheel speeds."""
    _MOVE(len(poses), solid, cell_size, poses, actions, wheel_base, dt, max_speed, new_poses, travelled)


def block_robots(poses, new_poses, travelled, radius):
    """Undo moves into another disc; returns (N,) bool of the robots held back."""
    blocked = np.empty(len(poses), dtype=np.bool_)
    _BLOCK(len(poses), poses, new_poses, travelled, 4.0 * radius * radius, blocked)
    return blocked
