import re

import numpy as np
import pytest

from colony import Cell, MapFormatError, World, WorldError

# 5 rows x 8 columns; first line is the top row (iy = 4).
TEXT = "########\n#......#\n#...#..#\n#..#...#\n########\n"


def test_text_map_orientation_follows_rep103():
    world = World.from_text(TEXT)
    assert (world.rows, world.cols) == (5, 8)
    assert world.width == 8 and world.height == 5
    # line 4 of the text is iy = 1 (second row from the bottom), column 4 is ix = 3
    assert world.solid[1, 3] and world.solid[2, 4]
    assert not world.solid[1, 4] and not world.solid[2, 3]
    assert world.is_free(np.array([3.5]), np.array([2.5]))[0]
    assert not world.is_free(np.array([3.5]), np.array([1.5]))[0]


def test_round_trip_through_text_and_file(tmp_path):
    world = World.from_text(TEXT)
    assert world.to_text() == TEXT
    path = tmp_path / "map.txt"
    world.save(path)
    assert World.load(path) == world
    assert World.load(path).name == "map"


def test_border_is_always_solid():
    grid = np.zeros((4, 5), dtype=bool)
    world = World(grid)
    assert world.solid[0].all() and world.solid[-1].all()
    assert world.solid[:, 0].all() and world.solid[:, -1].all()
    assert not world.solid[1:-1, 1:-1].any()
    assert not world.is_free(np.array([-0.5, 2.5]), np.array([1.5, 9.0])).any()


def test_world_is_immutable():
    world = World.from_text(TEXT)
    with pytest.raises(ValueError):
        world.solid[2, 2] = True


def test_cell_enum_characters():
    assert Cell.SOLID.value == "#" and Cell.FREE.value == "."


@pytest.mark.parametrize(
    ("text", "line", "column", "phrase"),
    [
        ("#####\n#...#\n#..#\n#####\n", 3, 5, "rectangular"),
        ("#####\n#.x.#\n#####\n", 2, 3, "unexpected character 'x'"),
        ("#####\n#####\n#####\n", 1, 1, "no free cell"),
        ("###\n#.#\n", 2, 1, "at least 3x3"),
        ("##\n#.\n##\n", 3, 1, "at least 3x3"),
    ],
)
def test_bad_maps_name_line_and_column(text, line, column, phrase):
    with pytest.raises(MapFormatError) as info:
        World.from_text(text)
    assert info.value.line == line and info.value.column == column
    assert f"line {line}, column {column}" in str(info.value)
    assert phrase in str(info.value)
    assert isinstance(info.value, ValueError)


def test_empty_map_refused():
    with pytest.raises(MapFormatError, match="empty"):
        World.from_text("\n\n")


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(WorldError, match="does not exist"):
        World.load(tmp_path / "missing.txt")
    bad = tmp_path / "bad.txt"
    bad.write_text("#####\n#.?.#\n#####\n")
    with pytest.raises(MapFormatError, match="bad.txt: line 2, column 3"):
        World.load(bad)


def test_invalid_construction():
    with pytest.raises(WorldError, match="2-D"):
        World(np.zeros(5, dtype=bool))
    with pytest.raises(WorldError, match="cell_size"):
        World(np.zeros((4, 4), dtype=bool), cell_size=0.0)


@pytest.mark.parametrize("separator", ["\f", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029", "\v"])
def test_only_newlines_end_rows(separator):
    text = "#####\n#..." + separator + "#\n#...#\n#####\n"
    with pytest.raises(MapFormatError, match=rf"line 2, column 5: unexpected character {re.escape(repr(separator))}"):
        World.from_text(text)


def test_a_stray_carriage_return_is_named_on_its_own_line():
    with pytest.raises(MapFormatError, match=r"line 3, column 3: unexpected character '\\r'"):
        World.from_text("#####\n#...#\n#.\r.#\n#####\n")
    # Windows line ends are line ends.
    assert World.from_text("#####\r\n#...#\r\n#####\r\n").rows == 3
