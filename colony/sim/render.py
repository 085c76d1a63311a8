"""Top-down pictures of a world and its robots, as in the paper's Figures 1 and 2."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from colony.memory import check_memory
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["draw_frame", "frame_bytes", "save_png", "save_gif"]

PIXELS_PER_CELL = 12
"""The pictures' scale: one cell is this many pixels across."""
_DRAW_COPIES = 4
"""Frame-sized arrays :func:`draw_frame` holds at its peak (the scaled rows, the image, the copy it returns)."""


def frame_bytes(world: World, *, pixels_per_cell: int = PIXELS_PER_CELL) -> int:
    """Bytes of one (rows * ppc, cols * ppc, 3) uint8 frame of ``world``."""
    return world.rows * world.cols * int(pixels_per_cell) ** 2 * 3

_FREE = (245, 245, 240)
_SOLID = (60, 60, 70)
_ROBOT = (200, 40, 40)
_HEADING = (255, 255, 255)
_RAY = (30, 120, 220)


def draw_frame(
    world: World,
    poses: np.ndarray | None = None,
    readings: np.ndarray | None = None,
    spec: RobotSpec | None = None,
    *,
    pixels_per_cell: int = PIXELS_PER_CELL,
) -> np.ndarray:
    """Render the world, robots with heading and (optionally) their sensor rays.

    Args:
        world: the grid to draw.
        poses: (N, 3) robot poses in world units and radians, or None for the bare world.
        readings: (N, S) range readings drawn as rays from each robot, or None.
        spec: robot parameters (sensor angles, disc radius); defaults to ``RobotSpec()``.
        pixels_per_cell: picture scale.

    Returns:
        (rows * ppc, cols * ppc, 3) uint8 image, north up.
    """
    spec = spec if spec is not None else RobotSpec()
    ppc = int(pixels_per_cell)
    check_memory(_DRAW_COPIES * frame_bytes(world, pixels_per_cell=ppc),
                 f"a {world.cols * ppc}x{world.rows * ppc}-pixel picture of a {world.cols}x{world.rows}-cell world")
    # Each cell becomes a ppc x ppc block; image row 0 is the top of the world.
    cells = np.where(world.solid[::-1, :, None], np.array(_SOLID, np.uint8), np.array(_FREE, np.uint8))
    image = Image.fromarray(np.repeat(np.repeat(cells, ppc, axis=0), ppc, axis=1).astype(np.uint8))
    if poses is None or len(poses) == 0:
        return np.asarray(image)
    draw = ImageDraw.Draw(image)
    scale = ppc / world.cell_size
    height_px = world.rows * ppc
    poses = np.asarray(poses, dtype=np.float64)

    def to_px(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x * scale, height_px - y * scale

    px, py = to_px(poses[:, 0], poses[:, 1])
    if readings is not None:
        angles = poses[:, 2:3] + spec.sensor_angles[None, :]
        ex, ey = to_px(
            poses[:, 0:1] + readings * np.cos(angles), poses[:, 1:2] + readings * np.sin(angles)
        )
        for i in range(len(poses)):
            for k in range(angles.shape[1]):
                draw.line([(px[i], py[i]), (ex[i, k], ey[i, k])], fill=_RAY, width=1)
    radius_px = max(2.0, spec.radius * scale)
    hx, hy = to_px(
        poses[:, 0] + spec.radius * np.cos(poses[:, 2]), poses[:, 1] + spec.radius * np.sin(poses[:, 2])
    )
    for i in range(len(poses)):
        box = [px[i] - radius_px, py[i] - radius_px, px[i] + radius_px, py[i] + radius_px]
        draw.ellipse(box, fill=_ROBOT)
        draw.line([(px[i], py[i]), (hx[i], hy[i])], fill=_HEADING, width=max(1, ppc // 8))
    return np.asarray(image)


def save_png(frame: np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write an (H, W, 3) uint8 frame as a PNG file."""
    path = Path(path)
    Image.fromarray(np.asarray(frame, dtype=np.uint8)).save(path, format="PNG")
    return path


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike[str], *, fps: float = 10.0) -> Path:
    """Write frames as an animated GIF that loops forever."""
    path = Path(path)
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    images[0].save(
        path, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0
    )
    return path
