"""colony: grid-world robot colony simulation, controllers and learning.

The simulator follows Nelson, Grant & Lee, "Using Genetic Algorithms to Capture Behavioral
Traits Exhibited by Knowledge Based Robot Agents": n differential-drive robots with seven
forward range sensors in m-by-m grid worlds of solid and free cells.
"""

# First: COLONY_THREADS, when set, sizes numba's thread team before anything imports numba.
from colony.threads import get_threads, set_threads  # isort: skip
# Then: every compiled kernel's disk cache stamped with all kernel modules' sources (colony.kernel_cache).
import colony.kernel_cache  # isort: skip  # noqa: F401
from colony.learning.dataset import Dataset, load_dataset
from colony.sim.env import ColonyEnv, env, parallel_env
from colony.rl import aggregate_v0, empty_v0, maze_v0, sb3_vec_env, vector_env
from colony.errors import (
    ActionError,
    ColonyError,
    ConfigError,
    ControllerFileError,
    DatasetError,
    HardwareError,
    MapFormatError,
    WorldError,
)
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel, RobotModelDistribution
from colony.sim.swarm import Swarm, random_poses
from colony.sim.world import Cell, World
from colony.sim.worldgen import WORLD_NAMES, aggregate_world, empty_world, make_world, maze_world

__version__ = "0.1.0"

__all__ = [
    "ActionError",
    "Cell",
    "ColonyEnv",
    "ColonyError",
    "ConfigError",
    "Dataset",
    "ControllerFileError",
    "DatasetError",
    "HardwareError",
    "MapFormatError",
    "RobotModel",
    "RobotModelDistribution",
    "RobotSpec",
    "Swarm",
    "WORLD_NAMES",
    "World",
    "WorldError",
    "aggregate_v0",
    "aggregate_world",
    "empty_v0",
    "empty_world",
    "env",
    "get_threads",
    "load_dataset",
    "make_world",
    "maze_v0",
    "maze_world",
    "parallel_env",
    "random_poses",
    "sb3_vec_env",
    "set_threads",
    "vector_env",
]


def __getattr__(name: str):
    # colony.hardware_env is loaded on first use, so `import colony` never imports python-can.
    if name == "hardware_env":
        from colony.hardware.env import hardware_env

        return hardware_env
    raise AttributeError(f"module 'colony' has no attribute {name!r}")
