"""Whole populations of controllers run in one compiled call of the simulator core.

Fitness-based evolution evaluates many candidate networks, each on several robots, for a
thousand steps. Stepping a :class:`~colony.sim.swarm.Swarm` and calling the controller in
numpy between steps costs a Python round trip per step; here the controller's compiled twin
(:mod:`colony.control.twin`) runs inside the step loop instead. P controllers drive R robots
each, ``P x R`` robots in one world, for T steps, and the sensing, motion and collision are the
core's own compiled functions (:func:`~colony.sim.kernels.sense_robot`,
:func:`~colony.sim.kernels.move_robot`, :func:`~colony.sim.kernels.robot_blocked`), so a robot
moves exactly as under the PettingZoo env.

Any controller with a twin can be evaluated here (:func:`evaluate_controllers`); the network
(:func:`evaluate_networks`) and the paper's rule controller (:func:`evaluate_rule`) have theirs.
Readings are rounded to float32 and each twin returns the float32 actions its ``act`` would,
so the results equal those of the env driven by the same controller from the same poses; see
``tests/colony/learning/test_population.py``. The network's float64 sums and logistic
function cannot follow numpy's BLAS and vector tanh to the last bit, so equality rests on the
float32 rounding of its actions: over 64 random networks x 10 robots x 1000 steps in a 64x64
maze, all 640 distances equal those of :func:`colony.control.rollout.run` with the MLPController.

Without ``interact`` (the paper's setting) every robot is independent, and each thread runs
whole robots through all T steps. With ``interact`` all ``P x R`` robots see and block each
other, as the core's discs do, and the threads meet after each step. Either way each robot's
arithmetic is the same whatever thread runs it, so a seed gives the same numbers bit for bit
at any thread budget (:func:`colony.set_threads`); a budget of one runs the serial kernels.

Shapes (P controllers, R robots each, W weights):
    chromosomes: (P, W) float64, laid out as :meth:`MLPController.to_chromosome`.
    poses: (P, R, 3) float64 ``x, y, heading`` (world units, radians); (R, 3) gives every
        controller the same starting poses (only without ``interact``).
    results: (P, R) arrays, see :class:`PopulationResult`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numba import types
from numpy.typing import ArrayLike, NDArray

from colony.control.controllers import RuleController
from colony.control.mlp import MLPController, pack_twin
from colony.control.rollout import STUCK_WINDOW
from colony.control.twin import FUNCTION_TYPE, Twin, twin_of
from colony import validate
from colony.errors import ConfigError
from colony.memory import check_memory
from colony.sim import dispatch
from colony.sim.kernels import move_robot, robot_blocked, sense_robot, sensor_directions
from colony.sim.robot import RobotSpec
from colony.sim.swarm import Swarm
from colony.sim.world import World

__all__ = ["PopulationResult", "evaluate_networks", "evaluate_controllers", "evaluate_rule", "floreano_term"]

@dataclass(frozen=True, slots=True)
class PopulationResult:
    """What each robot of a population run did.

    Attributes:
        distance: (P, R) float64 path length travelled, world units (the paper's measure).
        refused: (P, R) int64 steps whose move was refused (by a solid cell, or with
            ``interact`` another robot): the robot was driven but stayed in place.
        stuck: (P, R) bool, stayed within one cell of its final position for the last
            ``stuck_window`` steps, as :meth:`colony.control.rollout.Trajectory.stuck`.
        steps: T, the steps simulated.
        cells: (P, R) int64 distinct grid cells the robot's centre occupied, the start included
            (coverage), as :meth:`~colony.control.rollout.Trajectory.cells_visited`.
        displacement: (P, R) float64 straight-line distance from start to end, world units.
        turning: (P, R) float64 mean absolute heading change per step, radians.
        stuck_steps: (P, R) int64 steps at which the robot had stayed within one cell for the
            ``stuck_window`` steps before (:meth:`~colony.control.rollout.Trajectory.stuck_steps`).
        first_stuck: (P, R) int64 the first such step, -1 for a robot never stuck.
        floreano: (P, R) float64 mean over steps of Floreano and Mondada's obstacle-avoidance
            term ``V (1 - sqrt(dv)) (1 - i)`` (see :func:`floreano_term`).
    """

    distance: NDArray[np.float64]
    refused: NDArray[np.int64]
    stuck: NDArray[np.bool_]
    steps: int
    cells: NDArray[np.int64]
    displacement: NDArray[np.float64]
    turning: NDArray[np.float64]
    stuck_steps: NDArray[np.int64]
    first_stuck: NDArray[np.int64]
    floreano: NDArray[np.float64]


# Kernel arguments: body = (solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt,
# max_speed), the world and robot; twin, the controllers' compiled act; params (P, K), one row per
# controller. Each kernel has a serial and a parallel driver, each a function of its own (numba's
# disk cache keys by function, not by options); the serial ones run on a one-thread budget.
# ``ring`` keeps each robot's last ``window + 1`` positions (or all of a shorter run's), ``visited``
# one byte per grid cell and robot, ``tally`` the per-robot sums of the columns below.
_BODY = types.Tuple((types.boolean[:, ::1], types.float64, types.float64[::1], types.float64[::1], types.float64,
                     types.float64, types.float64, types.float64, types.float64))
_RUN = (_BODY, FUNCTION_TYPE, types.float64[:, ::1], types.int64[::1], types.float64[:, ::1], types.int64,
        types.float32[:, ::1], types.float64[:, ::1], types.float64[:, :, ::1], types.uint8[:, ::1],
        types.float64[:, ::1], types.float64[::1], types.int64[::1])
"""Argument types of the drivers: body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally,
distance, refused."""
_CELLS, _TURNING, _STUCK_STEPS, _FIRST_STUCK, _FLOREANO, _CONFINED = range(6)
"""Columns of ``tally``: cells visited, summed |heading change|, steps stuck, first step stuck, summed Floreano
term, and 1.0 while the robot is stuck at its latest pose (the stuck test's memory)."""
_TALLY = 6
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
        tally[i, _CELLS] += 1.0


@numba.njit(cache=True, inline="always")
def _record(i, p, x, y, old_heading, heading, cell_size, cols, ring, visited, tally):
    """Robot i reached pose index p at (x, y, heading): ring, cells, turning, and the stuck test at p."""
    keep = ring.shape[1]
    slot = p % keep
    ring[i, slot, 0] = x
    ring[i, slot, 1] = y
    _visit(i, x, y, cell_size, cols, visited, tally)
    turn = heading - old_heading
    tally[i, _TURNING] += abs(math.atan2(math.sin(turn), math.cos(turn)))
    window = keep - 1
    if p >= window:
        # Stuck at p: every pose of the last ``window`` steps lies within a cell of this one
        # (squared distances, as Trajectory.stuck_steps compares them). A robot stuck at p - 1
        # that has not moved since is stuck at p: its window lost a pose and gained a copy of
        # one it had. Otherwise the poses are scanned back from p; a moving robot leaves the
        # cell within a few steps, so the scan mostly stops early.
        previous = slot - 1 if slot > 0 else keep - 1
        confined = tally[i, _CONFINED] == 1.0 and ring[i, previous, 0] == x and ring[i, previous, 1] == y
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
        tally[i, _CONFINED] = 1.0 if confined else 0.0
        if confined:
            tally[i, _STUCK_STEPS] += 1.0
            if tally[i, _FIRST_STUCK] < 0.0:
                tally[i, _FIRST_STUCK] = p


@numba.njit(cache=True, inline="always")
def _run_robot(i, body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance, refused):
    """Robot i through all steps, in place on poses (robots that do not interact)."""
    solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt, max_speed = body
    cols = solid.shape[1]
    max_range = max_t * cell_size
    row = params[owner[i]]
    dist = 0.0
    count = 0
    ring[i, 0, 0] = poses[i, 0]
    ring[i, 0, 1] = poses[i, 1]
    _visit(i, poses[i, 0], poses[i, 1], cell_size, cols, visited, tally)
    for t in range(steps):
        sense_robot(solid, cell_size, poses, i, cos_a, sin_a, max_t, radius, False, obs)
        left, right = twin(row, obs, np.int64(i), scratch[i])
        tally[i, _FLOREANO] += floreano_term(left, right, _nearest(obs, i), max_speed, max_range)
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
def _independent_serial(body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                        refused):
    for i in range(poses.shape[0]):
        _run_robot(i, body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance, refused)


@_parallel
def _independent_parallel(body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                          refused):
    """Each thread runs whole robots through all steps."""
    for i in numba.prange(poses.shape[0]):
        _run_robot(i, body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance, refused)


# The interacting loop's per-robot phases are compiled as calls, not inlined: its step is
# dominated by the O(N^2) pair tests anyway, and it builds in half the time.
@numba.njit(cache=True)
def _propose(i, body, twin, params, owner, poses, obs, scratch, new, travelled, held, tally):
    """Robot i senses every disc, acts and moves into ``new``; ``held``: its move was refused by a cell."""
    solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt, max_speed = body
    sense_robot(solid, cell_size, poses, i, cos_a, sin_a, max_t, radius, True, obs)
    left, right = twin(params[owner[i]], obs, np.int64(i), scratch[i])
    tally[i, _FLOREANO] += floreano_term(left, right, _nearest(obs, i), max_speed, max_t * cell_size)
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
    if blocked[i]:
        new[i, 0] = poses[i, 0]
        new[i, 1] = poses[i, 1]
        travelled[i] = 0.0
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
def _interacting_serial(body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                        refused):
    (new, travelled, held, blocked), limit = _interacting_start(body, poses, ring, visited, tally)
    for t in range(steps):
        for i in range(poses.shape[0]):
            _propose(i, body, twin, params, owner, poses, obs, scratch, new, travelled, held, tally)
        for i in range(poses.shape[0]):
            _judge(i, poses, new, travelled, limit, blocked)
        for i in range(poses.shape[0]):
            _settle(i, t, body, poses, new, travelled, held, blocked, ring, visited, tally, distance, refused)


@_parallel
def _interacting_parallel(body, twin, params, owner, poses, steps, obs, scratch, ring, visited, tally, distance,
                          refused):
    """All robots sense and move, then moves into a disc are undone; the threads meet after each phase."""
    (new, travelled, held, blocked), limit = _interacting_start(body, poses, ring, visited, tally)
    for t in range(steps):
        for i in numba.prange(poses.shape[0]):
            _propose(i, body, twin, params, owner, poses, obs, scratch, new, travelled, held, tally)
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
def _confined(ring, final, count, cell_size, stuck):
    for i in range(ring.shape[0]):
        _confine(i, ring, final, count, cell_size, stuck)


def _entry(driver):
    """``driver`` compiled (or loaded from the disk cache) for :data:`_RUN`, its twin a first-class function.

    Declared, not inferred: passed a dispatcher, numba would compile (and cache) the loop anew for
    every twin; typed as a function of the twin's signature, one compilation serves them all.
    """
    if _RUN not in driver.overloads:
        driver.compile(_RUN)
    return driver.get_overload(_RUN)


def _start_poses(world: World, poses: ArrayLike, groups: int | None, spec: RobotSpec, interact: bool) -> NDArray:
    """(P, R, 3) validated poses, headings wrapped to [-pi, pi] as the Swarm does."""
    array = np.asarray(poses, dtype=np.float64)
    if array.ndim == 2 and groups is not None:
        if interact and groups > 1:
            raise ConfigError(
                "with interact=True every controller's robots need poses of their own, (P, R, 3): "
                "shared (R, 3) poses would put discs on top of each other"
            )
        array = np.broadcast_to(array, (groups, *array.shape))
    if array.ndim != 3 or array.shape[2] != 3 or (groups is not None and array.shape[0] != groups):
        want = f"({groups}, R, 3) or (R, 3)" if groups is not None else "(P, R, 3) or (R, 3)"
        raise ConfigError(f"poses must have shape {want} for x, y, heading; got {np.shape(poses)}")
    # The Swarm checks each pose lies in a free cell and wraps the headings, as the env's does.
    swarm = Swarm(world, array.reshape(-1, 3), spec, interact=interact)
    return np.array(swarm.poses, dtype=np.float64).reshape(array.shape)


def _simulate(world: World, poses: NDArray, spec: RobotSpec, steps: int, interact: bool, stuck_window: int,
              function, params: NDArray, scratch: int) -> PopulationResult:
    steps = validate.integer(steps, "steps", low=0)
    stuck_window = validate.integer(stuck_window, "stuck_window", low=0)
    groups, robots = poses.shape[:2]
    flat = np.ascontiguousarray(poses.reshape(-1, 3))
    n = len(flat)
    owner = np.repeat(np.arange(groups, dtype=np.int64), robots)
    distance = np.zeros(n)
    refused = np.zeros(n, dtype=np.int64)
    stuck = np.zeros(n, dtype=np.bool_)
    cos_a, sin_a = sensor_directions(spec.sensor_angles)
    keep = stuck_window + 1
    check_memory(n * (world.solid.size + 16 * keep + 8 * _TALLY), "a population run's coverage maps and pose rings")
    start = flat[:, :2].copy()
    ring = np.empty((n, keep, 2))
    visited = np.zeros((n, world.solid.size), dtype=np.uint8)
    tally = np.zeros((n, _TALLY))
    tally[:, _FIRST_STUCK] = -1.0
    body = (np.ascontiguousarray(world.solid), float(world.cell_size), cos_a, sin_a, spec.max_range / world.cell_size,
            float(spec.radius), float(spec.wheel_base), float(spec.dt), float(spec.max_wheel_speed))
    args = (body, function, np.ascontiguousarray(params, dtype=np.float64), owner, flat, int(steps),
            np.empty((n, spec.num_sensors), dtype=np.float32), np.zeros((n, max(int(scratch), 1))), ring, visited,
            tally, distance, refused)
    # The core's rule: interacting robots' threads meet after every step, independent ones' only at the end.
    count = dispatch.kernel_threads(n, 1 if interact else max(int(steps), 1))
    if count > 1:
        with dispatch.launch(n, count):
            _entry(_interacting_parallel if interact else _independent_parallel)(*args)
    else:
        _entry(_interacting_serial if interact else _independent_serial)(*args)
    _confined(ring, steps % keep, min(steps, stuck_window) + 1, float(world.cell_size), stuck)
    shape = (groups, robots)
    per_step = max(int(steps), 1)
    return PopulationResult(
        distance=distance.reshape(shape), refused=refused.reshape(shape), stuck=stuck.reshape(shape), steps=int(steps),
        cells=tally[:, _CELLS].astype(np.int64).reshape(shape),
        displacement=np.hypot(*(flat[:, :2] - start).T).reshape(shape),
        turning=(tally[:, _TURNING] / per_step).reshape(shape),
        stuck_steps=tally[:, _STUCK_STEPS].astype(np.int64).reshape(shape),
        first_stuck=tally[:, _FIRST_STUCK].astype(np.int64).reshape(shape),
        floreano=(tally[:, _FLOREANO] / per_step).reshape(shape),
    )


def evaluate_networks(
    world: World,
    chromosomes: ArrayLike,
    poses: ArrayLike,
    steps: int,
    spec: RobotSpec | None = None,
    *,
    n_hidden: int = 10,
    bias: bool = True,
    input_scale: ArrayLike | None = None,
    output_scale: ArrayLike | None = None,
    interact: bool = False,
    stuck_window: int = STUCK_WINDOW,
) -> PopulationResult:
    """Run P networks, each driving its R robots, for ``steps`` steps in one compiled call.

    Args:
        world: the grid world all robots share.
        chromosomes: (P, W) weights, each as :meth:`MLPController.to_chromosome` lays them out.
        poses: (P, R, 3) starting poses, or (R, 3) for the same poses for every network.
        steps: T, steps to simulate.
        spec: the robot; its sensors are the network's inputs, its two wheels the outputs.
        n_hidden, bias: the network's shape, as :meth:`MLPController.from_chromosome`.
        input_scale: factor on readings, 1/world units; default ``1 / spec.max_range``.
        output_scale: factor on outputs, world units/s; default ``spec.max_wheel_speed``.
        interact: all ``P x R`` robots are discs that see and block each other.
        stuck_window: steps of confinement that make a robot stuck.

    Raises:
        ConfigError: shapes disagree, a pose lies in a solid cell, or a number is out of range.
    """
    spec = spec if spec is not None else RobotSpec()
    weights = np.asarray(chromosomes, dtype=np.float64)
    if weights.ndim != 2:
        raise ConfigError(f"chromosomes must have shape (P, n_weights), got {weights.shape}")
    # Building the first network checks the shape and the scales once for all of them.
    first = MLPController.from_chromosome(
        weights[0] if len(weights) else np.zeros(0), n_inputs=spec.num_sensors, n_hidden=n_hidden, n_outputs=2,
        bias=bias, input_scale=1.0 / spec.max_range if input_scale is None else input_scale,
        output_scale=spec.max_wheel_speed if output_scale is None else output_scale,
    )
    if not np.isfinite(weights).all():
        row = int(np.argwhere(~np.isfinite(weights))[0, 0])
        raise ConfigError(f"chromosomes[{row}] holds NaN or infinite weights")
    start = _start_poses(world, poses, len(weights), spec, interact)
    head = first.twin()
    params = np.stack([pack_twin(w, first.n_hidden, first.bias, first.input_scale, first.output_scale)
                       for w in weights]) if len(weights) else np.zeros((0, len(head.params)))
    return _simulate(world, start, spec, steps, interact, stuck_window, head.function, params, head.scratch)


def evaluate_controllers(
    world: World,
    controllers: Sequence[object],
    poses: ArrayLike,
    steps: int,
    spec: RobotSpec | None = None,
    *,
    interact: bool = False,
    stuck_window: int = STUCK_WINDOW,
) -> PopulationResult:
    """Run P controllers with compiled twins (:mod:`colony.control.twin`) of one kind, R robots each.

    Raises:
        ConfigError: a controller has no twin, or its twin differs in kind or shape from the first's.
    """
    if not controllers:
        raise ConfigError("controllers is empty; give at least one controller with a compiled twin")
    twins: list[Twin] = []
    for index, controller in enumerate(controllers):
        found = twin_of(controller)
        if found is None:
            raise ConfigError(f"controllers[{index}] is a {type(controller).__name__}, which has no compiled twin "
                              "(a twin() method, see colony.control.twin); run it with colony.control.rollout.run")
        head = twins[0] if twins else found
        if found.function is not head.function or found.params.shape != head.params.shape \
                or found.scratch != head.scratch or not isinstance(controller, type(controllers[0])):
            raise ConfigError(f"controllers[{index}] ({controller!r}) differs in kind or shape from controllers[0] "
                              f"({controllers[0]!r}); evaluate controllers of one kind together")
        twins.append(found)
    spec = spec if spec is not None else RobotSpec()
    start = _start_poses(world, poses, len(controllers), spec, interact)
    return _simulate(world, start, spec, steps, interact, stuck_window, twins[0].function,
                     np.stack([t.params for t in twins]), twins[0].scratch)


def evaluate_rule(
    world: World,
    poses: ArrayLike,
    steps: int,
    spec: RobotSpec | None = None,
    *,
    rule: RuleController | None = None,
    interact: bool = False,
    stuck_window: int = STUCK_WINDOW,
) -> PopulationResult:
    """Run the rule controller on (G, R, 3) or (R, 3) poses in one compiled call; results (G, R)."""
    spec = spec if spec is not None else RobotSpec()
    found = (rule if rule is not None else RuleController()).twin()
    array = np.asarray(poses, dtype=np.float64)
    start = _start_poses(world, array[None] if array.ndim == 2 else array, None, spec, interact)
    params = np.broadcast_to(found.params, (len(start), len(found.params)))
    return _simulate(world, start, spec, steps, interact, stuck_window, found.function, params, found.scratch)
