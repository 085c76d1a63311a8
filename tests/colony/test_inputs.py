"""Every loader reads regular files only, and no more than they hold: a device, a FIFO or a folder is
refused unread with colony's one-line error, so ``colony train /dev/zero`` ends at once."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from colony import ColonyError, cli
from colony.learning.dataset import load_dataset
from colony.learning.evolution_config import EvolutionConfig
from colony.learning.evolution_state import load_state
from colony.control import weights_file
from colony.sim.world import World
from colony.study import task_file
from colony.study.config import StudyConfig, load_toml

LOADERS = {
    "recording": load_dataset,
    "weights": weights_file.read,
    "map": World.load,
    "study config": load_toml,
    "evolve config": EvolutionConfig.load,
    "evolve state": lambda path: load_state(Path(path), EvolutionConfig()),
}


@pytest.mark.parametrize("name", LOADERS)
@pytest.mark.parametrize("path, kind", [("/dev/zero", "a device"), (".", "a folder")])
def test_a_device_or_a_folder_is_refused_unread(name, path, kind):
    with pytest.raises(ColonyError, match=f"is {kind}, not a regular file; give the path of a file"):
        LOADERS[name](path)


@pytest.mark.parametrize("name", LOADERS)
def test_a_fifo_is_refused_without_waiting_for_a_writer(name, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    outcome: list[BaseException | None] = []

    def load():
        try:
            LOADERS[name](str(fifo))
            outcome.append(None)
        except BaseException as err:  # noqa: BLE001 - told to the test below
            outcome.append(err)
    reader = threading.Thread(target=load, daemon=True)
    reader.start()
    reader.join(timeout=20)
    blocked = reader.is_alive()
    if blocked:  # a loader that opened the FIFO for reading waits for a writer: give it one, and EOF
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        reader.join()
    assert not blocked, f"the {name} loader waited on a FIFO"
    assert isinstance(outcome[0], ColonyError) and "is a FIFO (named pipe), not a regular file" in str(outcome[0])


def test_a_task_file_that_is_a_device_is_recomputed_with_the_reason(tmp_path):
    (tmp_path / "seed_0.json").symlink_to("/dev/zero")
    result, why = task_file.read(tmp_path / "seed_0.json", StudyConfig(), 0)
    assert result is None and "is a device, not a regular file" in why


@pytest.mark.parametrize("argv", [["train", "/dev/zero", "--out", "{out}/w.npz"],
                                  ["export", "/dev/zero", "--to", "csv", "--out", "{out}/e.csv"],
                                  ["record", "--controller", "/dev/zero", "--out", "{out}/r.cds"]])
def test_commands_given_dev_zero_end_at_once_with_one_line(argv, tmp_path, capsys):
    assert cli.main([part.format(out=tmp_path) for part in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/dev/zero" in err and "is a device, not a regular file" in err
