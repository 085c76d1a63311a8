"""Figures of the reproduced study: Figure 4 bars, Figure 2 worlds, Figure 1 robot, training curve.

Figures are drawn on matplotlib ``Figure`` objects without pyplot, so they render headless.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from colony.sim.render import draw_frame
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["distance_bars", "worlds_figure", "robot_figure", "training_curve_figure"]

CONTROLLER_LABELS = {"rule": "rule-based", "random": "random", "neural": "neural network"}
_COLOURS = {"rule": "#4c72b0", "random": "#c44e52", "neural": "#55a868"}


def distance_bars(distance: Mapping[str, Mapping[str, Mapping[str, float]]], path: str | os.PathLike[str]) -> Path:
    """Figure 4: mean distance travelled per controller, one panel per world, std error bars."""
    worlds = list(distance)
    figure = Figure(figsize=(3.2 * len(worlds), 3.4), layout="constrained")
    axes = figure.subplots(1, len(worlds), squeeze=False)[0]
    for ax, world in zip(axes, worlds):
        controllers = list(distance[world])
        means = [distance[world][c]["mean"] for c in controllers]
        stds = [distance[world][c]["std"] for c in controllers]
        ax.bar(
            range(len(controllers)),
            means,
            yerr=stds,
            capsize=4,
            color=[_COLOURS.get(c, "grey") for c in controllers],
        )
        ax.set_xticks(range(len(controllers)), [CONTROLLER_LABELS.get(c, c) for c in controllers], rotation=20)
        steps = next(iter(distance[world].values()))["steps"]
        ax.set_title(f"{world.capitalize()} World ({steps} steps)")
        ax.set_ylabel("distance travelled (cells)")
    figure.savefig(path, dpi=120)
    return Path(path)


def worlds_figure(worlds: Sequence[World], path: str | os.PathLike[str]) -> Path:
    """Figure 2: the planar simulation worlds side by side."""
    figure = Figure(figsize=(3.2 * len(worlds), 3.4), layout="constrained")
    axes = figure.subplots(1, len(worlds), squeeze=False)[0]
    for ax, world in zip(axes, worlds):
        ax.imshow(draw_frame(world, pixels_per_cell=6))
        ax.set_title(f"{world.name.capitalize()} World")
        ax.set_axis_off()
    figure.savefig(path, dpi=120)
    return Path(path)


def robot_figure(
    world: World, pose: np.ndarray, readings: np.ndarray, spec: RobotSpec, path: str | os.PathLike[str], *, margin: int = 6
) -> Path:
    """Figure 1: one robot and its sensor rays among the matter around it (a close-up)."""
    ppc = 24
    frame = draw_frame(world, pose[None, :], readings[None, :], spec, pixels_per_cell=ppc)
    cx = int(pose[0] / world.cell_size)
    cy = world.rows - 1 - int(pose[1] / world.cell_size)
    top, bottom = max(0, cy - margin) * ppc, min(world.rows, cy + margin + 1) * ppc
    left, right = max(0, cx - margin) * ppc, min(world.cols, cx + margin + 1) * ppc
    figure = Figure(figsize=(4, 4), layout="constrained")
    ax = figure.subplots()
    ax.imshow(frame[top:bottom, left:right])
    ax.set_title("Robot with its seven range sensors")
    ax.set_axis_off()
    figure.savefig(path, dpi=120)
    return Path(path)


def training_curve_figure(
    curve: np.ndarray, path: str | os.PathLike[str], *, validation: np.ndarray | None = None
) -> Path:
    """Training error (eq. 5) per epoch, log scale."""
    figure = Figure(figsize=(5, 3.4), layout="constrained")
    ax = figure.subplots()
    ax.semilogy(np.arange(len(curve)), curve, label="training")
    if validation is not None and len(validation) == len(curve):
        ax.semilogy(np.arange(len(validation)), validation, label="held out")
        ax.legend()
    ax.set_xlabel("epoch (one pass over the examples)")
    ax.set_ylabel("mean squared error (scaled)")
    ax.set_title("Genetic training of the neural controller")
    figure.savefig(path, dpi=120)
    return Path(path)
