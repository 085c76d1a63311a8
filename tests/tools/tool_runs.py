"""What the collection tool's tests share: running the tool, finding its files, reading its summary."""

import functools
import re
import subprocess
import sys
import time
from pathlib import Path

from colony import load_dataset

TOOL = Path(__file__).resolve().parents[2] / "tools" / "collect_from_robots.py"


def eventually(predicate, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def number(text, label):
    """The number printed before ``label`` in the tool's summary (``"12 watchdog trips"`` -> 12)."""
    found = re.search(rf"(\d+) {re.escape(label)}", text)
    assert found, f"no '<n> {label}' in {text!r}"
    return int(found.group(1))


def partial_files(out):
    """The files a run writes before renaming them to ``out``: ``run.partial-<pid>.cds`` beside it."""
    return sorted(out.parent.glob(f"{out.stem}.partial-*{out.suffix}"))


_INTERRUPT_AT = """
import importlib.abc, os, runpy, signal, sys
target, tool = sys.argv[1], sys.argv[2]
sys.argv = [tool, *sys.argv[3:]]

class InterruptAt(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target_module=None):
        if name == target:
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)  # handled while this very import runs
        return None

sys.meta_path.insert(0, InterruptAt())
sys.path.insert(0, os.path.dirname(tool))
runpy.run_path(tool, run_name="__main__")
"""


def run_interrupted_at(module, *args, timeout_s=120):
    """Run the tool as a script with a Ctrl-C delivered the moment it starts to import ``module``."""
    return subprocess.run([sys.executable, "-c", _INTERRUPT_AT, module, str(TOOL), *args],
                          capture_output=True, text=True, timeout=timeout_s)


def start_tool(tmp_path, *extra, name="run.cds"):
    out = tmp_path / name
    proc = subprocess.Popen(
        [sys.executable, str(TOOL), "--duration", "60", "--out", str(out), "--flush-s", "0.2", "--quiet", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    return proc, out


def wait_for_rows(proc, out, rows, timeout_s=30.0):
    """Wait until the running tool's file (still under its temporary name) holds ``rows`` rows; return its path."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        for path in partial_files(out):
            try:
                if len(load_dataset(path)) >= rows:
                    return path
            except Exception:  # the header may not be on disk yet
                pass
        time.sleep(0.05)
    raise AssertionError("the tool recorded nothing in time")


def capture_mocks(monkeypatch):
    """Every mock colony the tool builds in this process, in order."""
    import colony.hardware.mock as mock_module

    made, build = [], mock_module.simulated_colony

    @functools.wraps(build)
    def recording(*args, **kwargs):
        made.append(build(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(mock_module, "simulated_colony", recording)
    return made


def capture_links(monkeypatch, before_stop=None):
    """Every Link the tool starts in this process; ``before_stop(link)`` runs as its stop() begins."""
    from firmware_protocol.host.link import Link

    links, start, stop = [], Link.start, Link.stop

    def recording_start(link):
        links.append(link)
        start(link)

    def hooked_stop(link):
        if before_stop is not None and link.running:
            before_stop(link)
        stop(link)

    monkeypatch.setattr(Link, "start", recording_start)
    monkeypatch.setattr(Link, "stop", hooked_stop)
    return links
