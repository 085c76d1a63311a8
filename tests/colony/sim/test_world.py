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


def test_a_saved_map_declares_its_size_and_refuses_to_load_cut_short(tmp_path):
    world = World.from_text(TEXT)
    path = tmp_path / "map.txt"
    world.save(path)
    text = path.read_text()
    assert text.splitlines()[0] == "map rows=5 cols=8" and World.load(path) == world
    cut = tmp_path / "cut.txt"
    cut.write_text("".join(text.splitlines(keepends=True)[:4]))  # cut at a line's end: three rows of five
    with pytest.raises(MapFormatError, match=r"cut.txt: line 5, column 1: the header declares 5 rows but the map "
                                             r"holds 3 \(the file was cut short\?\)"):
        World.load(cut)
    narrow = text.replace("#......#", "#.....#")
    with pytest.raises(MapFormatError, match="line 3, column 8: row has 7 cells but the header declares 8"):
        World.from_text(narrow)
    assert World.from_text(text.split("\n", 1)[1]) == world  # hand-drawn maps need no header


@pytest.mark.parametrize(("header", "phrase"), [
    ("map rows=1000000000 cols=5", "declares 1000000000x5 cells; allowed are 3 to 4096"),
    ("map rows=5", "must read 'map rows=R cols=C'"),
    ("map 5x8", "must read 'map rows=R cols=C'"),
])
def test_a_bad_header_is_refused_on_line_one(header, phrase):
    with pytest.raises(MapFormatError, match=rf"line 1, column 1: .*{re.escape(phrase)}"):
        World.from_text(header + "\n" + TEXT)


def test_a_map_too_large_to_hold_is_refused_before_it_is_parsed(tmp_path):
    import time

    path = tmp_path / "huge.txt"
    path.write_text(("#" * 6000 + "\n") * 6000)
    start = time.process_time()
    with pytest.raises(WorldError, match=r"huge.txt' is larger than .* bytes, more than a map of 4096 x 4096"):
        World.load(path)
    with pytest.raises(MapFormatError, match=r"line 1, column 1: the map is 3x5000 cells; at most 4096"):
        World.from_text(("#" * 5000 + "\n") * 3)
    assert time.process_time() - start < 1.0


def test_a_large_map_loads_at_the_speed_of_its_text():
    import time

    rng = np.random.default_rng(0)
    world = World(rng.random((2000, 2000)) < 0.3)
    text = world.to_text()
    start = time.process_time()
    assert World.from_text(text) == world
    assert time.process_time() - start < 5.0  # a per-cell Python loop takes 10 s and more


def test_mutated_maps_are_refused_or_load_exactly_what_the_file_draws(tmp_path):
    """Seeded mutations of a saved map: MapFormatError, or a world drawn cell for cell by the text, of the declared size."""
    from colony.sim.worldgen import make_world
    from mutation import Mutator, fuzz_files

    world = make_world("maze", 24, seed=np.random.default_rng(3))
    world.save(tmp_path / "maze.txt")
    tokens = (b"map rows=24 cols=24\n", b"map rows=999999 cols=3\n", b"\r\n", b"\xff", b"\xc3\xa9", "\u2028".encode(),
              b"#" * 24 + b"\n", b"." * 23 + b"\n", b"\n\n")

    def check(loaded, data):
        lines = [line.removesuffix("\r") for line in data.decode().split("\n")]
        if lines[0].startswith("map"):
            declared = [int(part.split("=")[1]) for part in lines[0].split()[1:]]
            assert [loaded.rows, loaded.cols] == declared
            lines = lines[1:]
        drawn = [line for line in lines if line.strip(" \t")]
        inner = np.array([[c == "#" for c in line] for line in drawn])[1:-1, 1:-1]
        np.testing.assert_array_equal(loaded.solid[::-1][1:-1, 1:-1], inner)

    outcome = fuzz_files(World.load, (tmp_path / "maze.txt").read_bytes(), tmp_path, ".txt", count=5000,
                         mutator=Mutator(11, tokens), allowed=WorldError, check=check)
    print(f"maps: {outcome}")
    assert outcome.escapes == [], outcome.escapes[:5]
    assert outcome.accepted > 5 and outcome.refused > 1000


MAP = "#####\n#...#\n#.#.#\n#####\n"


@pytest.mark.parametrize("text", ["\ufeff" + MAP, MAP.replace("\n", "\r\n"), "\ufeff" + MAP.replace("\n", "\r\n")])
def test_what_editors_add_unseen_is_taken_a_bom_and_crlf(tmp_path, text):
    (tmp_path / "m.txt").write_bytes(text.encode("utf-8"))
    assert World.load(tmp_path / "m.txt") == World.from_text(MAP)


@pytest.mark.parametrize("text, line, column, shown", [
    ("#####\n#.\t.#\n#####\n", 2, 3, r"'\\t'"),
    ("#####\n#..\r.#\n#####\n", 2, 4, r"'\\r'"),
    ("#####\n#.\ufeff.#\n#####\n", 2, 3, r"'\\ufeff'"),  # a BOM is taken at the start only
])
def test_what_would_change_the_drawing_is_refused_where_it_is(text, line, column, shown):
    with pytest.raises(MapFormatError, match=rf"line {line}, column {column}: unexpected character {shown}"):
        World.from_text(text)
