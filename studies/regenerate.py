"""Rerun every study under studies/ and refresh its tables and figures in docs/study.md.

Run from the repository root: ``python studies/regenerate.py [--jobs N] [--resume]``. Each
study's full outputs go to ``results/studies/NAME`` (tasks, per-robot tables); its side-by-side
table replaces the text between ``<!-- study:NAME -->`` and ``<!-- /study:NAME -->`` in
docs/study.md, and its figures are copied to ``docs/study/``. The prose around the tables,
the conclusions, is written by hand from them.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ("paper_vs_project", "transfer", "robustness", "coverage", "budget", "learned")
FIGURES = ("variants.png", "transfer_heatmap.png")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", default=None, help="worker processes (default: all cores)")
    parser.add_argument("--resume", action="store_true", help="keep finished tasks of an earlier run")
    parser.add_argument("--only", nargs="*", default=STUDIES, help="studies to run (default: all)")
    args = parser.parse_args(argv)
    doc = ROOT / "docs" / "study.md"
    text = doc.read_text()
    figures = ROOT / "docs" / "study"
    figures.mkdir(parents=True, exist_ok=True)
    for name in args.only:
        out = ROOT / "results" / "studies" / name
        command = [sys.executable, "-m", "colony.cli", "study", str(ROOT / "studies" / f"{name}.toml"),
                   "--out", str(out), "--quiet"]
        command += ["--jobs", args.jobs] if args.jobs else []
        command += ["--resume"] if args.resume else ["--force"]
        print("$", " ".join(command[2:]), flush=True)
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        table = (out / "study.md").read_text().strip()
        marker = re.compile(rf"(<!-- study:{name} -->\n).*?(<!-- /study:{name} -->)", re.S)
        if not marker.search(text):
            raise SystemExit(f"docs/study.md has no <!-- study:{name} --> ... <!-- /study:{name} --> block")
        text = marker.sub(lambda m: m.group(1) + table + "\n" + m.group(2), text)
        for figure in FIGURES:
            if (out / figure).exists():
                shutil.copyfile(out / figure, figures / f"{name}_{figure}")
        first = next(iter(json.loads((out / "study.json").read_text())["variants"]))
        shutil.copyfile(out / "variants" / first / "figure4_distance.png", figures / f"{name}_figure4_{first}.png")
    doc.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
