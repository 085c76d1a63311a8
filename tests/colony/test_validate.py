"""The shared checks: names that stay inside a folder, id ranges counted before they are listed, UTF-8 located."""

from __future__ import annotations

import time

import pytest

from colony import validate
from colony.errors import ConfigError, DatasetError


@pytest.mark.parametrize("name", [
    "/srv/elsewhere", "../../escaped", "..", ".", "", "a/b", "a\\b", "C:evil", "tasks\x00", "tab\there",
    ".hidden", "trailing.", "trailing ", "con", "NUL", "nul.json", "Com1", "lpt9.txt", "x" * 101, "what?", 7, None,
])
def test_a_name_that_could_leave_the_folder_or_not_be_a_file_is_refused(name):
    with pytest.raises(ConfigError, match=r"^variant name = .*allowed is a single file name"):
        validate.path_component(name, "variant name")


@pytest.mark.parametrize("name", ["paper", "bias", "noise_0.1", "train in maze", "console", "x" * 100, "Ünseen"])
def test_plain_names_pass(name):
    assert validate.path_component(name, "variant name") == name


@pytest.mark.parametrize(("text", "count"), [("0-9", 10), ("0-9,5-20", 21), ("0-20,5-6", 21), ("3,3,3", 1)])
def test_merged_ids_are_counted_once_each_against_the_bound(text, count):
    assert len(validate.id_list(text, "seeds", low=0, merge=True, most=count)) == count
    with pytest.raises(ConfigError, match="at most"):
        validate.id_list(text, "seeds", low=0, merge=True, most=count - 1)


def test_a_huge_range_is_refused_without_being_listed():
    start = time.process_time()
    with pytest.raises(ConfigError, match=r"seeds = '0-1000000000000': allowed is at most 100000 ids"):
        validate.id_list("0-1000000000000", "seeds", low=0, merge=True, most=100_000)
    assert time.process_time() - start < 1.0  # a list of 10**12 ids would take hours


@pytest.mark.parametrize("text", ["0-1_000", "+3", "٣", "1-2-3", "1 - 2x", "9" * 21])
def test_ids_are_plain_ascii_digits(text):
    with pytest.raises(ConfigError, match="allowed is ids like"):
        validate.id_list(text, "seeds", low=0, merge=True)


def test_undecodable_text_names_the_byte_offset_line_and_column():
    with pytest.raises(DatasetError, match=r"^metadata of r.cds is not UTF-8 text: byte 0xff at offset 7 "
                                           r"\(line 2, column 4\)"):
        validate.text(b"ab\ncd\xc3\xa9\xffe", "metadata of r.cds", error=DatasetError)
    assert validate.text("né\n".encode(), "x") == "né\n"
