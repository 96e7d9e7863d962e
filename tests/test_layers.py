"""The package's layers: no import cycle, the core without click, registries without their families.

The import graph is grimp's (every ``import`` statement, those inside functions too), with one edge
added where Python adds it: importing ``pkg.sub`` from outside ``pkg`` runs ``pkg/__init__.py``
first. A package's ``__init__`` importing its own submodules is not a cycle by that rule.
"""

from __future__ import annotations

import graphlib
import subprocess
import sys

import grimp
import pytest


@pytest.fixture(scope="module")
def graph():
    return grimp.build_graph("cnc_ilc", include_external_packages=True)


def _ancestors(m: str) -> set[str]:
    parts = m.split(".")
    return {".".join(parts[:i]) for i in range(2, len(parts))}


def _edges(graph) -> dict[str, set[str]]:
    own = {m for m in graph.modules if m.split(".")[0] == "cnc_ilc"}
    edges = {m: {w for w in graph.find_modules_directly_imported_by(m) if w in own} for m in own}
    for a in own:
        for b in list(edges[a]):
            edges[a] |= _ancestors(b) - _ancestors(a) - {a}
    return edges


def _cycle(edges: dict[str, set[str]]) -> list[str]:
    """One import cycle of the graph (a module -> the modules it imports), or [] if it has none:
    the standard library's topological sort refuses a graph with a cycle, naming one."""
    try:
        graphlib.TopologicalSorter(edges).prepare()
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return []


def test_the_cycle_finder_finds_a_cycle():
    cyc = _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert set(cyc) == {"a", "b", "c"}
    assert _cycle({"a": {"b"}, "b": set()}) == []


def test_the_package_has_no_import_cycle(graph):
    cyc = _cycle(_edges(graph))
    assert not cyc, "import cycle: " + " -> ".join(cyc)


def test_only_the_command_line_imports_click(graph):
    users = sorted(m for m in graph.find_modules_that_directly_import("click")
                   if not m.startswith("cnc_ilc.cli"))
    assert users == []
    assert graph.find_modules_that_directly_import("click")     # the CLI does: the query sees imports


def test_the_config_validates_names_without_importing_the_laws():
    # the learning laws import the config; the config lists their names from the catalogue
    code = ("import sys; from cnc_ilc.config import load_config; load_config(None, ['ilc.method=model-silc']); "
            "print(sorted(m for m in sys.modules if m.startswith('cnc_ilc.ilc.laws.') or m == 'cnc_ilc.ilc.learned'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['cnc_ilc.ilc.laws.base']"


def test_every_law_in_the_catalogue_is_found_under_its_name():
    from cnc_ilc.ilc.laws import CATALOGUE, REGISTRY

    assert [REGISTRY[n].name for n in CATALOGUE] == list(CATALOGUE)
