"""What checking untrusted files costs: maps, a weights bomb, a study's task files, quiet and beside CPU-bound neighbours.

Prints, in one run: the time to load a random 2000 x 2000 and the largest allowed (4096 x 4096)
text map; to refuse a 0.7 MB deflated 7-10,000,000-2 network of zeros (the weights bomb: 687 MiB
inflated) and a 4 kB study TOML declaring a billion seeds; and to check one stored task of the
paper's size (10 robots, 3 repetitions) as ``--resume`` does. Targets: a map loads in time
linear in its cells (4096 x 4096 within 2 s quiet); each refusal takes milliseconds, however
large what the file declares.

Run: ``python benchmarks/bench_loaders.py [--neighbours K]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from colony.control.mlp import MLPController
from colony.errors import ColonyError
from colony.sim.world import World
from colony.study import task_file
from colony.study.config import StudyConfig, config_from_mapping, load_toml
from load import add_arguments, columns, header, quiet_and_loaded, row


def _timed(action: Callable[[], object], repeats: int = 1) -> Callable[[], float]:
    """A measurement: seconds per call of ``action`` (a refusal counts as a call)."""
    def measure() -> float:
        start = time.perf_counter()
        for _ in range(repeats):
            try:
                action()
            except ColonyError:
                pass
        return (time.perf_counter() - start) / repeats
    return measure


def _zero_network(path: Path, hidden: int) -> Path:
    """A deflated 7-``hidden``-2 network of zeros, written member by member."""
    def header_bytes(shape: tuple[int, ...]) -> bytes:
        text = repr({"descr": "<f8", "fortran_order": False, "shape": shape}).encode("latin1")
        text += b" " * (64 - (10 + len(text) + 1) % 64) + b"\n"
        return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text

    small = {"format": np.array("colony.mlp"), "version": np.array(1), "layer_sizes": np.array([7, hidden, 2]),
             "bias": np.array(False), "input_scale": np.full(7, 0.2), "output_scale": np.full(2, 2.0)}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for key, value in small.items():
            with archive.open(f"{key}.npy", "w") as member:
                np.lib.format.write_array(member, value)
        for key, shape in {"hidden_weights": (7, hidden), "output_weights": (hidden, 2)}.items():
            with archive.open(f"{key}.npy", "w", force_zip64=True) as member:
                member.write(header_bytes(shape))
                for _ in range(shape[0] * shape[1] * 8 // 2**20):
                    member.write(bytes(2**20))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    args = parser.parse_args()
    header("colony loaders benchmark", args.neighbours)
    folder = Path(tempfile.mkdtemp())
    rng = np.random.default_rng(0)
    for side in (2000, 4096):
        World(rng.random((side, side)) < 0.3).save(folder / f"map{side}.txt")
    bomb = _zero_network(folder / "bomb.npz", 10_000_000)
    (folder / "seeds.toml").write_text('seeds = "0-1000000000"\n' + "# padding\n" * 400)
    config = StudyConfig(seeds=(0,), train_steps=50, steps_maze=1000, steps_aggregate=1000, steps_empty=100)
    shape = (config.repetitions, config.robots)
    worlds = {w: {"steps": config.steps[w], "controllers": {
        c: {"distance": rng.uniform(0, 100, shape).tolist(), "stuck": (rng.random(shape) < 0.1).tolist(),
            "speed_mean": 1.0, "speed_std": 0.5} for c in config.controllers}} for w in config.steps}
    chromosome = rng.normal(size=MLPController.chromosome_length(7, config.training.hidden, 2, config.training.bias)).tolist()
    result = {"format": 1, "seed": 0, "key": config.key(),
              "recording": {"steps": 50, "examples": 500, "corner_escapes": 20}, "random_speed": [1.2, 0.6],
              "training": {"neural": {"n_hidden": config.training.hidden, "bias": config.training.bias, "chromosome": chromosome}},
              "worlds": worlds, "seconds": 12.0}
    task_file.write(folder / "seed_0.json", result)

    print(columns(args.neighbours))
    for side in (2000, 4096):
        seconds = quiet_and_loaded(_timed(lambda: World.load(folder / f"map{side}.txt")), args.neighbours)
        print(row(f"load a {side} x {side} map", *seconds, "s", spec=".3f"))
    refusals = {
        f"refuse the weights bomb ({bomb.stat().st_size / 1e6:.2f} MB)": lambda: MLPController.load(bomb),
        "refuse a billion seeds": lambda: config_from_mapping(load_toml(folder / "seeds.toml")[0]),
        "check one stored task (resume)": lambda: task_file.read(folder / "seed_0.json", config, 0),
    }
    for label, action in refusals.items():
        seconds = quiet_and_loaded(_timed(action, repeats=20), args.neighbours)
        print(row(label, *(None if s is None else s * 1e3 for s in seconds), "ms", spec=".2f"))


if __name__ == "__main__":
    main()
