"""Top-down pictures of a world and its robots, as in the paper's Figures 1 and 2."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from colony.memory import check_memory
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["TRAIL_STEPS", "Trails", "draw_frame", "frame_bytes", "save_png", "save_gif"]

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
_TRAIL = (235, 150, 150)
_LABEL = (20, 20, 20)
_CAPTION_BOX = (255, 255, 255)
TRAIL_STEPS = 20
"""Steps of each robot's path an env's frame shows behind it."""


class Trails:
    """The last ``steps`` positions of N robots, for the frames: (steps, N, 2) world units, NaN before the first."""

    def __init__(self, num_robots: int, steps: int = TRAIL_STEPS) -> None:
        self._ring = np.full((steps, num_robots, 2), np.nan)
        self._next = 0
        self._count = 0

    def clear(self, poses: np.ndarray) -> None:
        """Start every trail afresh at ``poses`` (N, 3)."""
        self._ring.fill(np.nan)
        self._next = self._count = 0
        self.add(poses)

    def add(self, poses: np.ndarray) -> None:
        """Append every robot's position of ``poses`` (N, 3)."""
        self._ring[self._next] = np.asarray(poses)[:, :2]
        self._next = (self._next + 1) % len(self._ring)
        self._count = min(self._count + 1, len(self._ring))

    def paths(self) -> np.ndarray:
        """(N, K, 2) each robot's positions, oldest first; K <= ``steps`` (those added since :meth:`clear`)."""
        order = (np.arange(self._count) + self._next - self._count) % len(self._ring)
        return self._ring[order].transpose(1, 0, 2)


def draw_frame(
    world: World,
    poses: np.ndarray | None = None,
    readings: np.ndarray | None = None,
    spec: RobotSpec | None = None,
    *,
    pixels_per_cell: int = PIXELS_PER_CELL,
    trails: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
    caption: str | None = None,
) -> np.ndarray:
    """Render the world, robots with heading and (optionally) their sensor rays, trails, ids and a caption.

    Args:
        world: the grid to draw.
        poses: (N, 3) robot poses in world units and radians, or None for the bare world.
        readings: (N, S) range readings drawn as rays from each robot, or None.
        spec: robot parameters (sensor angles, disc radius); defaults to ``RobotSpec()``.
        pixels_per_cell: picture scale.
        trails: (N, K, 2) each robot's recent positions, oldest first, drawn as a line behind it.
        labels: one text per robot (its id), drawn beside it.
        caption: text in the top-left corner (``"step 37"``).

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
    draw = ImageDraw.Draw(image)
    if poses is None or len(poses) == 0:
        _caption(draw, caption, ppc)
        return np.asarray(image)
    scale = ppc / world.cell_size
    height_px = world.rows * ppc
    poses = np.asarray(poses, dtype=np.float64)

    def to_px(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x * scale, height_px - y * scale

    px, py = to_px(poses[:, 0], poses[:, 1])
    if trails is not None:
        tx, ty = to_px(trails[..., 0], trails[..., 1])
        for i in range(min(len(poses), len(trails))):
            points = [(x, y) for x, y in zip(tx[i].tolist(), ty[i].tolist()) if x == x and y == y]  # NaN-free
            if len(points) > 1:
                draw.line(points + [(float(px[i]), float(py[i]))], fill=_TRAIL, width=max(1, ppc // 6))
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
    if labels is not None:
        font = _font(ppc)
        for i, label in enumerate(labels[: len(poses)]):
            draw.text((px[i] + radius_px, py[i] - radius_px), str(label), fill=_LABEL, font=font, anchor="ld")
    _caption(draw, caption, ppc)
    return np.asarray(image)


def _font(ppc: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=max(8, ppc))


def _caption(draw: ImageDraw.ImageDraw, caption: str | None, ppc: int) -> None:
    """``caption`` on a white box in the top-left corner, over the border wall."""
    if not caption:
        return
    font = _font(ppc)
    left, top, right, bottom = draw.textbbox((2, 1), caption, font=font)
    draw.rectangle((left - 2, top - 1, right + 2, bottom + 1), fill=_CAPTION_BOX)
    draw.text((2, 1), caption, fill=_LABEL, font=font)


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
