"""Generated files are current, and the checker notices when one is not."""

import json

from firmware_protocol import SCHEMA_HASH
from firmware_protocol.codegen.generate import PACKAGE_DIR, main, products, stale
from firmware_protocol.codegen.vectors import load_vectors, vectors_text

ROOT = PACKAGE_DIR.parent


def test_checked_in_generated_files_match_the_schema_table():
    assert stale(ROOT) == [], "run `python -m firmware_protocol.generate` and commit the result"


def test_check_reports_a_hand_edited_file_and_main_rewrites_it(tmp_path, capsys):
    assert main(["--root", str(tmp_path)]) == 0
    assert main(["--root", str(tmp_path), "--check"]) == 0
    dbc = tmp_path / "firmware_protocol" / "colony.dbc"
    dbc.write_text(dbc.read_text() + "\n", encoding="utf-8")
    assert main(["--root", str(tmp_path), "--check"]) == 1
    assert "colony.dbc" in capsys.readouterr().err
    assert main(["--root", str(tmp_path)]) == 0
    assert stale(tmp_path) == []


def test_products_cover_dbc_c_sources_and_the_protocol_page():
    names = sorted(path.name for path in products(ROOT))
    assert names == ["colony.dbc", "colony_protocol.c", "colony_protocol.h", "protocol.md"]


def test_golden_vectors_are_what_the_codec_produces_now():
    # The file is written deliberately with --golden; this says when a codec change moved bytes.
    assert load_vectors() == json.loads(vectors_text())


def test_generated_texts_name_the_schema_hash():
    for path, text in products(ROOT).items():
        assert f"{SCHEMA_HASH:04X}" in text, path
