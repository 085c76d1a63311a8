"""The batched simulator core: arrays of robots in, arrays out.

This is the one place the paper's step rule (Section II) runs: sense, act, move, and a
move into a solid cell is refused. The PettingZoo environment, the study's replicates and
the mock robots all drive a :class:`Swarm`; users whose swarms are too large for per-agent
dicts can drive it directly.

Glossary of arrays (N robots, S sensors):
    poses: (N, 3) float64, ``x, y`` in world units and ``heading`` in radians in [-pi, pi],
        counter-clockwise from +x.
    interaction: with ``interact=True`` sensing and blocking compare every pair of robots,
        O(N^2) per step; without it (the paper's setting) every robot costs the same.
    actions: (N, 2) wheel speeds ``left, right`` in world units per second.
    observations: (N, S) float32 range readings in world units, in ``[0, max_range]``.
    travelled: (N,) float64 path length of the last step, in world units.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from colony.sim import kernels, model_kernels
from colony import validate
from colony.errors import ActionError, ConfigError
from colony.memory import check_memory
from colony.sim.model_kernels import ModelArrays, ModelState
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel
from colony.sim.world import World

__all__ = ["Swarm", "as_poses", "check_robot_count", "check_separation", "random_poses", "robot_memory"]


def _numbers(values: object) -> np.ndarray | None:
    """``values`` as a float64 array if they are real numbers (not bool, str, complex), else None."""
    try:
        array = np.asarray(values)
    except (TypeError, ValueError):  # ragged nesting
        return None
    if array.dtype.kind not in "iuf":
        return None
    return array.astype(np.float64, copy=False)


def as_poses(poses: object, world: World, *, name: str = "poses", count: int | None = None) -> np.ndarray:
    """``poses`` as (N, 3) float64 (N = ``count`` if given), each finite and in a free cell of ``world``.

    The one parser of poses a user gives (a :class:`Swarm`, ``parallel_env().reset(options=...)``).

    Raises:
        ConfigError: naming ``name``, the bad row or shape, and what is allowed.
    """
    array = _numbers(poses)
    if array is None:
        raise ConfigError(f"{name} must be numbers (x, y in world units, heading in radians); got {poses!r}")
    if array.ndim != 2 or array.shape[1] != 3:
        raise ConfigError(f"{name} must have shape ({'N' if count is None else count}, 3) for x, y, heading; "
                          f"got {array.shape}")
    if count is not None and len(array) != count:
        raise ConfigError(f"{name} must have shape ({count}, 3) for x, y, heading; got {array.shape}")
    if not np.isfinite(array).all():
        row = int(np.argwhere(~np.isfinite(array))[0, 0])
        raise ConfigError(f"{name}[{row}] = {array[row].tolist()} is not finite")
    free = world.is_free(array[:, 0], array[:, 1])
    if not free.all():
        row = int(np.flatnonzero(~free)[0])
        raise ConfigError(
            f"{name}[{row}] = ({array[row, 0]:g}, {array[row, 1]:g}) lies in a solid cell or "
            f"outside the {world.width:g}x{world.height:g} world; place robots in free cells"
        )
    out = np.array(array, dtype=np.float64, order="C", copy=True)
    out[:, 2] = np.arctan2(np.sin(out[:, 2]), np.cos(out[:, 2]))
    return out


def check_separation(poses: np.ndarray, radius: float, *, label: str = "robot {}") -> None:
    """Refuse poses that put two interacting discs of ``radius`` closer than two radii.

    Raises:
        ConfigError: naming the closest pair (``label`` formatted with each index) and their distance.
    """
    if len(poses) < 2:
        return
    from scipy.spatial import KDTree  # O(N log N); a pairwise matrix would need N^2 memory

    distance, nearest = KDTree(poses[:, :2]).query(poses[:, :2], k=2)
    i = int(np.argmin(distance[:, 1]))
    if distance[i, 1] < 2 * radius:
        i, j = sorted((i, int(nearest[i, 1])))
        raise ConfigError(
            f"{label.format(i)} and {label.format(j)} are {distance[i, 1]:.3g} apart, closer than two radii "
            f"({2 * radius:g}); interacting discs must not overlap"
        )


def robot_memory(n: int, num_sensors: int = 7) -> int:
    """Bytes the core and a rollout allocate for ``n`` robots: poses (twice, plus the draw),
    travelled distances, actions, and (N, S) float32 readings with the caller's copies."""
    return int(n) * (8 * (3 * 4 + 2 * 3 + 2) + 4 * num_sensors * 3)


def check_robot_count(n: int, num_sensors: int = 7) -> None:
    """Refuse a swarm of ``n`` robots whose arrays would not fit in this machine's memory."""
    check_memory(robot_memory(n, num_sensors), f"{n} robots")


def random_poses(
    world: World,
    n: int,
    rng: np.random.Generator,
    *,
    min_separation: float = 0.0,
) -> np.ndarray:
    """(n, 3) poses drawn uniformly in free cells, headings uniform in [-pi, pi).

    With ``min_separation`` > 0 (interacting discs), robots are at least that far apart;
    the draw is refused when the world has no room for them.
    """
    n = validate.integer(n, "number of robots", low=0)
    check_robot_count(n)
    free = world.free_cells
    poses = np.empty((n, 3), dtype=np.float64)
    if min_separation <= 0.0:
        cells = free[rng.integers(len(free), size=n)]
        offsets = rng.random((n, 2))
        poses[:, 0] = (cells[:, 1] + offsets[:, 0]) * world.cell_size
        poses[:, 1] = (cells[:, 0] + offsets[:, 1]) * world.cell_size
        poses[:, 2] = rng.uniform(-np.pi, np.pi, size=n)
        return poses
    placed = 0
    for _ in range(200):
        # Rejection sampling in batches: keep candidates far enough from those placed.
        batch = max(2 * (n - placed), 16)
        cells = free[rng.integers(len(free), size=batch)]
        cand = (cells[:, ::-1] + rng.random((batch, 2))) * world.cell_size
        for point in cand:
            if placed == n:
                break
            if placed == 0 or np.min(np.hypot(*(poses[:placed, :2] - point).T)) >= min_separation:
                poses[placed, :2] = point
                placed += 1
        if placed == n:
            poses[:, 2] = rng.uniform(-np.pi, np.pi, size=n)
            return poses
    raise ConfigError(
        f"could not place {n} robots {min_separation:g} apart in the free cells of this world; "
        "use fewer robots, a smaller radius, or a larger world"
    )


class Swarm:
    """N robots in one world, stepped together by compiled kernels.

    Args:
        world: the grid world.
        poses: (N, 3) initial poses; each must lie in a free cell and, with ``interact``,
            at least two radii from every other.
        spec: robot parameters shared by all robots.
        interact: robots are discs of ``spec.radius`` that block each other and appear to
            each other's sensors (off in the paper).
        sensor_noise: standard deviation of Gaussian noise on each reading, world units.
        rng: the generator noise is drawn from; required when ``sensor_noise`` > 0 or the robot
            model draws noise or dropouts (each robot's noise key is drawn from it here).
        robot_model: how the robots depart from the ideal one (:class:`~colony.sim.robot_model.RobotModel`),
            one for all or a sequence of N (robot order); None or the ideal model runs the ideal
            kernels, bit for bit. A model stating a ``period_s`` has its latency converted to steps
            of ``spec.dt`` (:meth:`~colony.sim.robot_model.RobotModel.at_step`; refused when no whole
            ratio apart). The model's state (wheel speeds under lag, commands in flight under
            latency) starts at rest.
    """

    def __init__(
        self,
        world: World,
        poses: np.ndarray,
        spec: RobotSpec | None = None,
        *,
        interact: bool = False,
        sensor_noise: float = 0.0,
        rng: np.random.Generator | None = None,
        robot_model: RobotModel | Sequence[RobotModel] | None = None,
    ) -> None:
        self.world = world
        self.spec = spec if spec is not None else RobotSpec()
        self.spec.check_world(world.cell_size)
        validate.real(sensor_noise, "sensor_noise", low=0)
        if sensor_noise > 0 and rng is None:
            raise ConfigError("sensor_noise > 0 needs a seeded numpy.random.Generator as rng")
        self.interact = bool(interact)
        self.sensor_noise = float(sensor_noise)
        self.rng = rng
        self._solid = np.ascontiguousarray(world.solid)
        self._cos_a, self._sin_a = kernels.sensor_directions(self.spec.sensor_angles)
        self._poses = as_poses(poses, world)
        check_robot_count(len(self._poses), self.spec.num_sensors)
        if self.interact:
            check_separation(self._poses, self.spec.radius)
        self._spare = np.empty_like(self._poses)
        self.travelled = np.zeros(len(self._poses), dtype=np.float64)
        self._model: ModelArrays | None = None
        self._state: ModelState | None = None
        if robot_model is not None and not (isinstance(robot_model, RobotModel) and robot_model.is_ideal):
            if not isinstance(robot_model, RobotModel) and (isinstance(robot_model, (str, bytes))
                                                            or not isinstance(robot_model, Sequence)):
                raise ConfigError(f"robot_model = {robot_model!r}: give a RobotModel or a sequence of one per robot")
            arrays = ModelArrays.pack(robot_model, self.spec, self.num_robots)
            if not all(m.is_ideal for m in arrays.models):
                self._model = arrays
                self._state = arrays.state(rng)

    @property
    def robot_models(self) -> tuple[RobotModel, ...]:
        """Each robot's model, robot order (the ideal model for every robot without one)."""
        if self._model is None:
            return (RobotModel.ideal(),) * self.num_robots
        return self._model.models

    @property
    def model_state(self) -> ModelState | None:
        """The robot models' state between steps (wheel speeds, commands in flight, counters); None when ideal."""
        return self._state

    @property
    def num_robots(self) -> int:
        """Number of robots N."""
        return len(self._poses)

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) float64 current poses; a read-only view, valid until the next step."""
        view = self._poses.view()
        view.flags.writeable = False
        return view

    def set_poses(self, poses: np.ndarray) -> None:
        """Place the robots exactly; each pose must lie in a free cell (discs apart if interacting)."""
        poses = as_poses(poses, self.world)
        if len(poses) != self.num_robots:
            raise ConfigError(f"expected poses for {self.num_robots} robots, got {len(poses)}")
        if self.interact:
            check_separation(poses, self.spec.radius)
        self._poses = poses
        self._spare = np.empty_like(poses)
        self.travelled = np.zeros(len(poses), dtype=np.float64)
        if self._state is not None:  # placed robots start at rest; the noise goes on from where it was
            self._state.wheels[:] = 0.0
            self._state.queue[:] = 0.0

    def sense(self) -> np.ndarray:
        """(N, S) float32 range readings at the current poses (paper step 1)."""
        out = np.empty((self.num_robots, self.spec.num_sensors), dtype=np.float32)
        if self._model is not None and self._state is not None:
            model_kernels.sense_modelled(self._solid, self.world.cell_size, self._poses, self._cos_a, self._sin_a,
                                         self.spec.max_range / self.world.cell_size, self.spec.radius, self.interact,
                                         self._model, self._state, out)
        else:
            kernels.sense(
                self._solid,
                self.world.cell_size,
                self._poses,
                self._cos_a,
                self._sin_a,
                self.spec.max_range / self.world.cell_size,
                self.spec.radius,
                self.interact,
                out,
            )
        if self.sensor_noise > 0 and self.rng is not None:  # __init__ refuses noise without an rng
            out += self.rng.normal(0.0, self.sensor_noise, size=out.shape).astype(np.float32)
            np.clip(out, 0.0, np.float32(self.spec.max_range), out=out)
        return out

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Apply (N, 2) wheel speeds for one time step (paper steps 2-4).

        Speeds beyond ``spec.max_wheel_speed`` are clipped. Returns (N,) float64 path
        length travelled (0 for a robot whose move was refused).

        Raises:
            ActionError: wrong shape, or a value that is NaN or infinite.
        """
        numbers = _numbers(actions)
        if numbers is None:
            raise ActionError(f"actions must be numbers (left, right wheel speeds); got {actions!r}")
        actions = numbers
        if actions.shape != (self.num_robots, 2):
            raise ActionError(
                f"actions must have shape ({self.num_robots}, 2) for left, right wheel speeds; "
                f"got {actions.shape}"
            )
        if not np.isfinite(actions).all():
            row = int(np.argwhere(~np.isfinite(actions))[0, 0])
            raise ActionError(f"actions[{row}] = {actions[row].tolist()} is not finite")
        new = self._spare
        travelled = np.empty(self.num_robots, dtype=np.float64)
        spec = self.spec
        if self._model is not None and self._state is not None:
            model_kernels.move_modelled(self._solid, self.world.cell_size, self._poses, np.ascontiguousarray(actions),
                                        self._model, self._state, spec.dt, spec.max_wheel_speed, new, travelled)
        else:
            kernels.move(
                self._solid,
                self.world.cell_size,
                self._poses,
                np.ascontiguousarray(actions),
                spec.wheel_base,
                spec.dt,
                spec.max_wheel_speed,
                new,
                travelled,
            )
        if self.interact:
            kernels.block_robots(self._poses, new, travelled, spec.radius)
        self._spare, self._poses = self._poses, new
        self.travelled = travelled
        return travelled
