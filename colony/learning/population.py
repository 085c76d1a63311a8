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

from colony import threads
from colony.control.controllers import RuleController
from colony.control.mlp import MLPController, pack_twin
from colony.control.rollout import STUCK_WINDOW
from colony.control.twin import FUNCTION_TYPE, Twin, twin_of
from colony import validate
from colony.errors import ConfigError
from colony.sim.kernels import PARALLEL_THRESHOLD, move_robot, robot_blocked, sense_robot, sensor_directions
from colony.sim.robot import RobotSpec
from colony.sim.swarm import Swarm
from colony.sim.world import World

__all__ = ["PopulationResult", "evaluate_networks", "evaluate_controllers", "evaluate_rule"]

_CHUNK_ROBOTS = 8
"""Robots per chunk of work handed to a thread."""
_MIN_PARALLEL = 4 * _CHUNK_ROBOTS
"""Independent robots below which the serial loop runs: fewer chunks than would keep two threads busy.
Interacting robots meet after every step, so they go parallel only from the core's PARALLEL_THRESHOLD."""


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
    """

    distance: NDArray[np.float64]
    refused: NDArray[np.int64]
    stuck: NDArray[np.bool_]
    steps: int


# Kernel arguments: body = (solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt,
# max_speed), the world and robot; twin, the controllers' compiled act; params (P, K), one row per
# controller. Each kernel has a serial and a parallel driver, each a function of its own (numba's
# disk cache keys by function, not by options); the serial ones run on a one-thread budget.
_BODY = types.Tuple((types.boolean[:, ::1], types.float64, types.float64[::1], types.float64[::1], types.float64,
                     types.float64, types.float64, types.float64, types.float64))
_RUN = (_BODY, FUNCTION_TYPE, types.float64[:, ::1], types.int64[::1], types.float64[:, ::1], types.int64,
        types.float32[:, ::1], types.float64[:, ::1], types.float64[:, :, ::1], types.float64[::1], types.int64[::1])
"""Argument types of the drivers: body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused."""
_serial = numba.njit(cache=True, nogil=True)
_parallel = numba.njit(cache=True, nogil=True, parallel=True)


@numba.njit(cache=True, inline="always")
def _run_robot(i, body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused):
    """Robot i through all steps, in place on poses (robots that do not interact)."""
    solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt, max_speed = body
    keep = ring.shape[1]
    first = steps + 1 - keep  # the first pose index the stuck test looks at
    row = params[owner[i]]
    dist = 0.0
    count = 0
    if first == 0:
        ring[i, 0, 0] = poses[i, 0]
        ring[i, 0, 1] = poses[i, 1]
    for t in range(steps):
        sense_robot(solid, cell_size, poses, i, cos_a, sin_a, max_t, radius, False, obs)
        left, right = twin(row, obs, np.int64(i), scratch[i])
        x, y, h, d, no = move_robot(
            solid, cell_size, poses[i, 0], poses[i, 1], poses[i, 2], left, right, wheel_base, dt, max_speed
        )
        poses[i, 0] = x
        poses[i, 1] = y
        poses[i, 2] = h
        dist += d
        if no:
            count += 1
        if t + 1 >= first:
            slot = (t + 1) % keep
            ring[i, slot, 0] = x
            ring[i, slot, 1] = y
    distance[i] = dist
    refused[i] = count


@_serial
def _independent_serial(body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused):
    for i in range(poses.shape[0]):
        _run_robot(i, body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused)


@_parallel
def _independent_parallel(body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused):
    """Each thread runs whole robots through all steps."""
    for i in numba.prange(poses.shape[0]):
        _run_robot(i, body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused)


# The interacting loop's per-robot phases are compiled as calls, not inlined: its step is
# dominated by the O(N^2) pair tests anyway, and it builds in half the time.
@numba.njit(cache=True)
def _propose(i, body, twin, params, owner, poses, obs, scratch, new, travelled, held):
    """Robot i senses every disc, acts and moves into ``new``; ``held``: its move was refused by a cell."""
    solid, cell_size, cos_a, sin_a, max_t, radius, wheel_base, dt, max_speed = body
    sense_robot(solid, cell_size, poses, i, cos_a, sin_a, max_t, radius, True, obs)
    left, right = twin(params[owner[i]], obs, np.int64(i), scratch[i])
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
def _settle(i, t, steps, poses, new, travelled, held, blocked, ring, distance, refused):
    """Robot i's move, undone if it was blocked by a disc, becomes its pose; its tallies and ring follow."""
    keep = ring.shape[1]
    if blocked[i]:
        new[i, 0] = poses[i, 0]
        new[i, 1] = poses[i, 1]
        travelled[i] = 0.0
        held[i] = True
    poses[i, 0] = new[i, 0]
    poses[i, 1] = new[i, 1]
    poses[i, 2] = new[i, 2]
    distance[i] += travelled[i]
    if held[i]:
        refused[i] += 1
    if t + 1 >= steps + 1 - keep:
        slot = (t + 1) % keep
        ring[i, slot, 0] = poses[i, 0]
        ring[i, slot, 1] = poses[i, 1]


@numba.njit(cache=True, inline="always")
def _interacting_start(body, poses, ring, steps):
    """Scratch arrays (new, travelled, held, blocked) and the disc limit; the ring's first pose if kept."""
    n = poses.shape[0]
    if steps + 1 - ring.shape[1] == 0:
        ring[:, 0, :] = poses[:, :2]
    scratch = (np.empty_like(poses), np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_))
    return scratch, 4.0 * body[5] * body[5]


# Two passes as in kernels.block_robots: every robot is judged on the same new poses.
@_serial
def _interacting_serial(body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused):
    (new, travelled, held, blocked), limit = _interacting_start(body, poses, ring, steps)
    for t in range(steps):
        for i in range(poses.shape[0]):
            _propose(i, body, twin, params, owner, poses, obs, scratch, new, travelled, held)
        for i in range(poses.shape[0]):
            _judge(i, poses, new, travelled, limit, blocked)
        for i in range(poses.shape[0]):
            _settle(i, t, steps, poses, new, travelled, held, blocked, ring, distance, refused)


@_parallel
def _interacting_parallel(body, twin, params, owner, poses, steps, obs, scratch, ring, distance, refused):
    """All robots sense and move, then moves into a disc are undone; the threads meet after each phase."""
    (new, travelled, held, blocked), limit = _interacting_start(body, poses, ring, steps)
    for t in range(steps):
        for i in numba.prange(poses.shape[0]):
            _propose(i, body, twin, params, owner, poses, obs, scratch, new, travelled, held)
        for i in numba.prange(poses.shape[0]):
            _judge(i, poses, new, travelled, limit, blocked)
        for i in numba.prange(poses.shape[0]):
            _settle(i, t, steps, poses, new, travelled, held, blocked, ring, distance, refused)


@numba.njit(cache=True, inline="always")
def _confine(i, ring, final, cell_size, stuck):
    """stuck[i]: every pose robot i kept in ``ring`` lies within a cell of the one in slot ``final``."""
    confined = True
    for s in range(ring.shape[1]):
        if not math.hypot(ring[i, s, 0] - ring[i, final, 0], ring[i, s, 1] - ring[i, final, 1]) < cell_size:
            confined = False
            break
    stuck[i] = confined


@_serial
def _confined(ring, final, cell_size, stuck):
    for i in range(ring.shape[0]):
        _confine(i, ring, final, cell_size, stuck)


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
    keep = min(steps, stuck_window) + 1
    ring = np.empty((n, keep, 2))
    body = (np.ascontiguousarray(world.solid), float(world.cell_size), cos_a, sin_a, spec.max_range / world.cell_size,
            float(spec.radius), float(spec.wheel_base), float(spec.dt), float(spec.max_wheel_speed))
    args = (body, function, np.ascontiguousarray(params, dtype=np.float64), owner, flat, int(steps),
            np.empty((n, spec.num_sensors), dtype=np.float32), np.zeros((n, max(int(scratch), 1))), ring, distance,
            refused)
    count = threads.parallel_threads() if n >= (PARALLEL_THRESHOLD if interact else _MIN_PARALLEL) else 1
    if count > 1:
        kernel = _interacting_parallel if interact else _independent_parallel
        # Small chunks handed out as threads free up: a thread slowed by other work on the machine
        # holds up the rest by a few robots, not by half of them.
        with threads.numba_threads(count), numba.parallel_chunksize(_CHUNK_ROBOTS):
            _entry(kernel)(*args)
    else:
        _entry(_interacting_serial if interact else _independent_serial)(*args)
    _confined(ring, steps % keep, float(world.cell_size), stuck)
    shape = (groups, robots)
    return PopulationResult(distance.reshape(shape), refused.reshape(shape), stuck.reshape(shape), int(steps))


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
