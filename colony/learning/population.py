"""Whole populations of controllers run in one compiled call of the simulator core.

Fitness-based evolution evaluates many candidate networks, each on several robots, for a
thousand steps. Stepping a :class:`~colony.sim.swarm.Swarm` and calling the controller in
numpy between steps costs a Python round trip per step; here the controller's compiled twin
(:mod:`colony.control.twin`) runs inside the step loop instead (the loops:
:mod:`colony.learning.population_loops`). P controllers drive R robots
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

Robot models (:mod:`colony.sim.robot_model`): ``robot_model`` is one model for every robot, R
models (robot slot r of every controller gets the r-th, so all candidates meet the same robots),
or P x R (controller-major); the equations are the core's (:mod:`colony.sim.model_kernels`), and
noise keys are drawn from ``rng`` as a :class:`~colony.sim.swarm.Swarm` of the P x R robots draws them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from colony.control.controllers import RuleController
from colony.control.mlp import MLPController, pack_twin
from colony.control.rollout import STUCK_WINDOW
from colony.control.twin import Twin, twin_of
from colony import validate
from colony.errors import ConfigError
from colony.memory import check_memory
from colony.sim import dispatch
from colony.learning import population_loops as loops
from colony.learning.population_loops import floreano_term
from colony.sim.kernels import sensor_directions
from colony.sim.model_kernels import ModelArrays
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel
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


_NO_MODEL = (False, np.zeros(0, dtype=np.int64), np.zeros((0, 12)), np.zeros((0, 5)), np.zeros((0, 1)),
             np.zeros((0, 1)), np.zeros((0, 2)),
             np.zeros((0, 1, 2)), np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.uint64))


def _model(robot_model: RobotModel | Sequence[RobotModel] | None, spec: RobotSpec, groups: int, robots: int,
           rng: np.random.Generator | None) -> tuple:
    """The loops' model tuple (see :data:`colony.learning.population_loops.MODEL`) for P x R robots."""
    if robot_model is None or (isinstance(robot_model, RobotModel) and robot_model.is_ideal):
        return _NO_MODEL
    if not isinstance(robot_model, RobotModel):
        models = tuple(robot_model)
        if len(models) == robots:
            models = models * groups
        elif len(models) != groups * robots:
            raise ConfigError(f"robot_model lists {len(models)} models; give one, {robots} (one per robot slot) or "
                              f"{groups * robots} (one per robot, controller-major)")
        robot_model = models
    arrays = ModelArrays.pack(robot_model, spec, groups * robots)
    if all(m.is_ideal for m in arrays.models):
        return _NO_MODEL
    state = arrays.state(rng)
    return (True, arrays.index, arrays.actuators, arrays.sensors, arrays.curve_distance, arrays.curve_reading,
            state.wheels,
            state.queue, state.counts, state.keys)


def _simulate(world: World, poses: NDArray, spec: RobotSpec, steps: int, interact: bool, stuck_window: int,
              function, params: NDArray, scratch: int, robot_model: RobotModel | Sequence[RobotModel] | None = None,
              rng: np.random.Generator | None = None) -> PopulationResult:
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
    check_memory(n * (world.solid.size + 16 * keep + 8 * loops.TALLY), "a population run's coverage maps and pose rings")
    start = flat[:, :2].copy()
    ring = np.empty((n, keep, 2))
    visited = np.zeros((n, world.solid.size), dtype=np.uint8)
    tally = np.zeros((n, loops.TALLY))
    tally[:, loops.FIRST_STUCK] = -1.0
    body = (np.ascontiguousarray(world.solid), float(world.cell_size), cos_a, sin_a, spec.max_range / world.cell_size,
            float(spec.radius), float(spec.wheel_base), float(spec.dt), float(spec.max_wheel_speed))
    model = _model(robot_model, spec, groups, robots, rng)
    args = (body, model, function, np.ascontiguousarray(params, dtype=np.float64), owner, flat, int(steps),
            np.empty((n, spec.num_sensors), dtype=np.float32), np.zeros((n, max(int(scratch), 1))), ring, visited,
            tally, distance, refused)
    # The core's rule: interacting robots' threads meet after every step, independent ones' only at the end.
    between = 1 if interact else max(int(steps), 1)
    count = dispatch.kernel_threads(n, between)
    if count > 1:
        with dispatch.launch(n, count, between):
            loops.entry(loops.interacting_parallel if interact else loops.independent_parallel)(*args)
    else:
        loops.entry(loops.interacting_serial if interact else loops.independent_serial)(*args)
    loops.confined(ring, steps % keep, min(steps, stuck_window) + 1, float(world.cell_size), stuck)
    shape = (groups, robots)
    per_step = max(int(steps), 1)
    return PopulationResult(
        distance=distance.reshape(shape), refused=refused.reshape(shape), stuck=stuck.reshape(shape), steps=int(steps),
        cells=tally[:, loops.CELLS].astype(np.int64).reshape(shape),
        displacement=np.hypot(*(flat[:, :2] - start).T).reshape(shape),
        turning=(tally[:, loops.TURNING] / per_step).reshape(shape),
        stuck_steps=tally[:, loops.STUCK_STEPS].astype(np.int64).reshape(shape),
        first_stuck=tally[:, loops.FIRST_STUCK].astype(np.int64).reshape(shape),
        floreano=(tally[:, loops.FLOREANO] / per_step).reshape(shape),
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
    robot_model: RobotModel | Sequence[RobotModel] | None = None,
    rng: np.random.Generator | None = None,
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
        robot_model: one model, R or P x R (see the module docstring); None: the ideal robot.
        rng: the generator the noise keys are drawn from; needed when a model has noise or dropouts.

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
    return _simulate(world, start, spec, steps, interact, stuck_window, head.function, params, head.scratch,
                     robot_model, rng)


def evaluate_controllers(
    world: World,
    controllers: Sequence[object],
    poses: ArrayLike,
    steps: int,
    spec: RobotSpec | None = None,
    *,
    interact: bool = False,
    stuck_window: int = STUCK_WINDOW,
    robot_model: RobotModel | Sequence[RobotModel] | None = None,
    rng: np.random.Generator | None = None,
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
                     np.stack([t.params for t in twins]), twins[0].scratch, robot_model, rng)


def evaluate_rule(
    world: World,
    poses: ArrayLike,
    steps: int,
    spec: RobotSpec | None = None,
    *,
    rule: RuleController | None = None,
    interact: bool = False,
    stuck_window: int = STUCK_WINDOW,
    robot_model: RobotModel | Sequence[RobotModel] | None = None,
    rng: np.random.Generator | None = None,
) -> PopulationResult:
    """Run the rule controller on (G, R, 3) or (R, 3) poses in one compiled call; results (G, R).

    ``robot_model`` and ``rng`` as :func:`evaluate_networks`.
    """
    spec = spec if spec is not None else RobotSpec()
    found = (rule if rule is not None else RuleController()).twin()
    array = np.asarray(poses, dtype=np.float64)
    start = _start_poses(world, array[None] if array.ndim == 2 else array, None, spec, interact)
    params = np.broadcast_to(found.params, (len(start), len(found.params)))
    return _simulate(world, start, spec, steps, interact, stuck_window, found.function, params, found.scratch,
                     robot_model, rng)
