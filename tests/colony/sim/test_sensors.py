"""Range sensors against hand-computed geometry on a non-square map."""

import math

import numpy as np
import pytest

from colony import RobotSpec, Swarm, World

# 5 rows x 8 columns: solid cells (ix=3, iy=1) and (ix=4, iy=2) touch at the corner (4, 2).
TEXT = "########\n#......#\n#...#..#\n#..#...#\n########\n"
WORLD = World.from_text(TEXT)


def reading(x, y, heading, sensor=3, max_range=10.0):
    spec = RobotSpec(max_range=max_range)
    return float(Swarm(WORLD, np.array([[x, y, heading]]), spec).sense()[0, sensor])


def test_sensor_directions():
    angles = np.rad2deg(RobotSpec().sensor_angles)
    np.testing.assert_allclose(angles, [-45, -30, -15, 0, 15, 30, 45])
    assert RobotSpec(num_sensors=3, sensor_spacing_deg=20).sensor_angles.tolist() == pytest.approx(
        np.deg2rad([-20, 0, 20]).tolist()
    )


@pytest.mark.parametrize(
    ("x", "y", "heading", "expected"),
    [
        (1.5, 2.5, 0.0, 2.5),  # east along row 2 to the face of (4, 2) at x = 4
        (1.5, 2.5, math.pi, 0.5),  # west to the border face at x = 1
        (1.5, 2.5, math.pi / 2, 1.5),  # north to the border face at y = 4
        (1.5, 2.5, -math.pi / 2, 1.5),  # south to the border face at y = 1
        (3.5, 3.5, -math.pi / 2, 1.5),  # south onto the top face of (3, 1)
        (6.5, 1.5, math.pi, 2.5),  # west along row 1 to the face of (3, 1) at x = 4
        (6.5, 3.5, math.pi, 5.5),  # west along the top row to the border
    ],
)
def test_axis_aligned(x, y, heading, expected):
    assert reading(x, y, heading) == pytest.approx(expected, abs=1e-6)


def test_capped_at_max_range():
    assert reading(6.5, 3.5, math.pi, max_range=5.0) == pytest.approx(5.0)
    assert reading(6.5, 3.5, math.pi, max_range=5.6) == pytest.approx(5.5, abs=1e-6)


def test_diagonal_hits_a_face():
    # Sensor 6 looks 45 degrees left of east: the line y = x - 0.25 passes above both inner
    # solid cells and meets the top border face y = 4 at x = 4.25.
    assert reading(1.5, 1.25, 0.0, sensor=6) == pytest.approx(2.75 * math.sqrt(2), abs=1e-6)
    # Heading north, sensor 0 looks north-east along y = x, through free corners (2, 2) and
    # (3, 3), to the border corner (4, 4).
    assert reading(1.5, 1.5, math.pi / 2, sensor=0) == pytest.approx(2.5 * math.sqrt(2), abs=1e-6)


def test_ray_through_the_corner_of_two_solid_cells_is_stopped():
    # From (3.5, 2.5) heading south-east, the ray passes the corner (4, 2) shared by solid
    # cells (4, 2) and (3, 1): it stops there. cos(-pi/4) and sin(-pi/4) differ by one ulp, so
    # the walk steps into (4, 2) first rather than taking the corner rule; the tests below
    # reach the rule itself.
    value = reading(3.5, 2.5, -math.pi / 4)
    assert value == pytest.approx(0.5 * math.sqrt(2), abs=1e-6)


def test_grazing_a_face_does_not_stop_the_ray():
    # Along y = 2 (the top face of solid (3, 1)) eastward: the ray passes over (3, 1) and stops
    # at the face of (4, 2) at x = 4.
    assert reading(1.5, 2.0, 0.0) == pytest.approx(2.5, abs=1e-9)


def test_cell_size_scales_readings():
    world = World(WORLD.solid, cell_size=2.0)
    spec = RobotSpec(max_range=20.0, max_wheel_speed=2.0)
    value = Swarm(world, np.array([[3.0, 5.0, 0.0]]), spec).sense()[0, 3]
    assert value == pytest.approx(5.0, abs=1e-6)



@pytest.mark.parametrize("cell_size", [0.1, 0.3, 0.7, 1.1])
def test_kernels_and_is_free_agree_on_the_cell_of_a_point_on_a_boundary(cell_size):
    # x = 3 * cell_size computed in floating point lands a hair either side of the face of the
    # solid column 3; sensing and motion must take the cell World.is_free takes.
    solid = np.zeros((10, 10), bool)
    solid[:, 3] = True
    world = World(solid, cell_size=cell_size)
    spec = RobotSpec(max_wheel_speed=2.0 * cell_size, dt=0.1, max_range=5.0 * cell_size)
    y = 5.5 * cell_size
    for x in np.nextafter(3 * cell_size, [-np.inf, np.inf]).tolist() + [3 * cell_size]:
        if not world.is_free(np.array([x]), np.array([y]))[0]:
            continue
        swarm = Swarm(world, np.array([[x, y, math.pi]]), spec)
        # Facing away from the wall, the centre sensor sees the border's inner face at x = cell_size.
        assert swarm.sense()[0, 3] == pytest.approx(x - cell_size, rel=1e-5)
        assert swarm.step(np.array([[spec.max_wheel_speed] * 2]))[0] > 0


@pytest.mark.parametrize("cell_size", [0.1, 0.7])
def test_motion_never_ends_where_is_free_says_solid(cell_size):
    solid = np.zeros((12, 12), bool)
    solid[:, 5] = True
    world = World(solid, cell_size=cell_size)
    spec = RobotSpec(max_wheel_speed=2.0 * cell_size, dt=0.1, max_range=5.0 * cell_size)
    rng = np.random.default_rng(3)
    n = 2000
    poses = np.column_stack([
        np.full(n, 5 * cell_size) - rng.uniform(0.0, 0.3 * cell_size, n),
        rng.uniform(1.5, 10.5, n) * cell_size,
        rng.uniform(-0.5, 0.5, n),
    ])
    swarm = Swarm(world, poses, spec)
    for _ in range(20):
        swarm.step(np.full((n, 2), spec.max_wheel_speed))
        assert world.is_free(swarm.poses[:, 0], swarm.poses[:, 1]).all()

def test_readings_are_float32_within_range_and_noise_is_seeded():
    spec = RobotSpec(max_range=5.0)
    poses = np.array([[1.5, 2.5, 0.0], [6.5, 3.5, math.pi]])
    clean = Swarm(WORLD, poses, spec).sense()
    assert clean.dtype == np.float32 and clean.shape == (2, 7)
    a = Swarm(WORLD, poses, spec, sensor_noise=0.1, rng=np.random.default_rng(5)).sense()
    b = Swarm(WORLD, poses, spec, sensor_noise=0.1, rng=np.random.default_rng(5)).sense()
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, clean)
    assert (a >= 0).all() and (a <= 5.0).all()
    assert np.abs(a - clean).max() < 0.6


def test_axis_aligned_rays_from_a_grid_line_agree_for_every_sensor():
    # From (3, 2), on the top face of solid (3, 1), every sensor turned to look due west must
    # read the same 2.0 to the border: rotation round-off must not tip a ray into the wall below.
    spec = RobotSpec(max_range=10.0)
    for k, angle in enumerate(spec.sensor_angles):
        pose = np.array([[3.0, 2.0, math.pi - angle]])
        value = Swarm(WORLD, pose, spec).sense()[0, k]
        assert value == pytest.approx(2.0, abs=1e-9), (k, value)


# The corner rule of the ray walk (kernels.cast_ray): a ray that meets a cell corner exactly is
# stopped there if either cell it passes between is solid. cos(pi/4) and sin(pi/4) differ by one
# ulp, so headings never hit a corner exactly; these rays use exactly equal components.
DIAGONAL = math.sqrt(0.5)


def corner_grid(*solid_cells):
    """A 7x7 grid, border solid, with the given (ix, iy) cells solid."""
    solid = np.zeros((7, 7), dtype=np.bool_)
    solid[0, :] = solid[-1, :] = solid[:, 0] = solid[:, -1] = True
    for ix, iy in solid_cells:
        solid[iy, ix] = True
    return solid


def cast(solid, ox, oy, dx, dy, max_t=20.0):
    from colony.sim import kernels

    return kernels.cast_ray(solid, ox, oy, dx, dy, max_t)


@pytest.mark.parametrize("blocker", [(3, 1), (2, 2)], ids=["solid-on-the-x-side", "solid-on-the-y-side"])
def test_a_ray_through_a_corner_with_one_solid_side_stops_at_the_corner(blocker):
    # From the centre of (2, 1) north-east: the ray meets corner (3, 2) between (3, 1) and (2, 2).
    value = cast(corner_grid(blocker), 2.5, 1.5, DIAGONAL, DIAGONAL)
    assert value == pytest.approx(0.5 / DIAGONAL, rel=1e-12)


def test_a_ray_through_a_corner_between_free_cells_goes_on():
    # Corners (3, 2), (4, 3) and (5, 4) lie between free cells; the ray stops at corner (6, 5),
    # where the solid border begins: three and a half diagonals.
    value = cast(corner_grid(), 2.5, 1.5, DIAGONAL, DIAGONAL)
    assert value == pytest.approx(3.5 / DIAGONAL, rel=1e-12)


def test_a_ray_through_the_corner_of_two_diagonal_solid_cells_stops_either_way():
    # Solid (2, 2) and (3, 3) touch at corner (3, 3); rays through it from the two free cells
    # beside them, (3, 2) going north-west and (2, 3) going south-east, are stopped there.
    solid = corner_grid((2, 2), (3, 3))
    assert cast(solid, 3.5, 2.5, -DIAGONAL, DIAGONAL) == pytest.approx(0.5 / DIAGONAL, rel=1e-12)
    assert cast(solid, 2.5, 3.5, DIAGONAL, -DIAGONAL) == pytest.approx(0.5 / DIAGONAL, rel=1e-12)
    # Capped by max_range before the corner is reached.
    assert cast(solid, 3.5, 2.5, -DIAGONAL, DIAGONAL, max_t=0.25) == 0.25


def test_a_robot_whose_ray_meets_a_corner_exactly_sees_the_corner_rule():
    # Heading -pi/4 from (3.27, 2.73): the distances to x = 4 and to y = 2 come out equal in
    # floating point, so the straight-ahead ray meets corner (4, 2) exactly, between the solid
    # cells (4, 2) and (3, 1), and stops there instead of slipping on into (4, 1).
    spec = RobotSpec(max_range=10.0)
    assert (4 - 3.27) / math.cos(-math.pi / 4) == (2 - 2.73) / math.sin(-math.pi / 4)
    value = float(Swarm(WORLD, np.array([[3.27, 2.73, -math.pi / 4]]), spec).sense()[0, 3])
    assert value == pytest.approx(0.73 * math.sqrt(2), abs=1e-6)
