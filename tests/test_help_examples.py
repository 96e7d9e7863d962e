"""Every example in every ``--help`` runs as given, from the repository root.

A command's examples run in order, each after the one before (an example may read what an
earlier one wrote), in a scratch directory holding copies of the repository's ``gcode_samples/``,
``configs/`` and ``docs/``: the repository root as a user has it, which the examples must not
change. Examples that start LinuxCNC, or read a program with its interpreter, need it installed.
"""

from __future__ import annotations

import shlex
import shutil

import click
import pytest

from cnc_ilc.cli import main

from .conftest import ROOT, require_linuxcnc
from .test_linuxcnc import _why_not


def _commands(cmd=main, path=("cncilc",)):
    yield path, cmd
    if isinstance(cmd, click.Group):
        for name, sub in cmd.commands.items():
            yield from _commands(sub, (*path, name))


def _examples() -> list[tuple[str, list[str]]]:
    out = []
    for path, cmd in _commands():
        text = cmd.get_help(click.Context(cmd, info_name=" ".join(path)))
        lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("cncilc ")]
        if lines:
            out.append((" ".join(path), lines))
    return out


EXAMPLES = _examples()


def test_every_command_shows_an_example():
    shown = {name for name, _ in EXAMPLES}
    every = {" ".join(path) for path, cmd in _commands() if not isinstance(cmd, click.Group)}
    # a command without examples of its own is shown in its group's
    grouped = {name for name in every if name.rsplit(" ", 1)[0] in shown and name.count(" ") > 1}
    assert every - shown - grouped == set()


@pytest.mark.parametrize(("command", "lines"), EXAMPLES, ids=[name for name, _ in EXAMPLES])
def test_every_help_example_runs_as_given(runner, tmp_path, monkeypatch, command, lines):
    if any(" linuxcnc " in f" {ln} " for ln in lines):
        require_linuxcnc(_why_not(), "LinuxCNC")
    for sub in ("gcode_samples", "configs", "docs"):
        shutil.copytree(ROOT / sub, tmp_path / sub)
    monkeypatch.chdir(tmp_path)
    for line in lines:
        res = runner.invoke(main, shlex.split(line)[1:])
        assert res.exit_code == 0, f"{line}\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"
    for sub in ("gcode_samples", "configs"):        # the repository's own files are left as they were
        for p in (ROOT / sub).iterdir():
            assert (tmp_path / sub / p.name).read_bytes() == p.read_bytes(), p
