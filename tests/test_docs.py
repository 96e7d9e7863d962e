"""The documentation: a short README, a site that builds strictly, command outputs that are current."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import ROOT


def _docs_outputs():
    spec = importlib.util.spec_from_file_location("docs_outputs", ROOT / "scripts" / "docs_outputs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300


def test_every_page_is_in_the_site_and_every_link_resolves(tmp_path):
    # mkdocs --strict: a page left out of the nav, a broken link or anchor is an error
    mkdocs = str(Path(sys.executable).with_name("mkdocs"))
    if not Path(mkdocs).exists():
        pytest.skip("mkdocs is not installed (pip install -e '.[test]')")
    res = subprocess.run([mkdocs, "build", "--strict", "-q", "-d", str(tmp_path / "site")], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "site" / "design" / "index.html").exists()


def test_every_command_output_in_the_docs_is_a_fresh_run():
    mod = _docs_outputs()
    found = [m.group(1) for p in mod.doc_files() for m in mod.blocks(p.read_text())]
    assert "compensate gcode_samples/saddle.nc --iters 7 --quiet" in found      # the README's real run
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "docs_outputs.py"), "--check"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_a_drifted_figure_is_caught_and_a_last_digit_is_not():
    mod = _docs_outputs()
    assert not mod.agree("eps_p [um]      6.401", "eps_p [um]      6.429")    # the README's old drift
    assert mod.agree("eps_p [um]      6.4240", "eps_p [um]      6.4241")     # a last digit rounded apart
    assert not mod.agree("wrote a.nc", "wrote b.nc")
    row = "   3     1.4565 ( 77.3)     0.5292 ( 87.0)  1.4320e-04 ( 67.3)  3.8341e-05 ( 87.3)     0.39"
    assert mod.agree(row, row.replace("0.39", "1.27"))                         # wall time is not compared
    assert not mod.agree(row, row.replace("0.5292", "0.5392"))


def test_every_figure_in_the_prose_comes_from_a_run_named_on_its_page():
    # the --check above compares them with fresh runs; here: each reads a run its page names
    # (a constant written as an expression would be a figure that cannot drift)
    import re

    mod = _docs_outputs()
    figs = {p.name: mod.page_figures(p.read_text()) for p in mod.doc_files()}
    assert len(figs["learning.md"]) >= 100
    assert figs["circle.md"]
    assert figs["reference.md"]
    for p in mod.doc_files():
        text = p.read_text()
        runs = set(mod.page_runs(text))
        for m in mod.page_figures(text):
            assert set(re.findall(r"\b\w+\b", m.group(5))) & runs, (p.name, m.group(0))


def test_a_figure_keeps_its_format_and_a_drifted_one_is_caught():
    mod = _docs_outputs()
    cache = {"run x": {"a": 0.12345, "b": -96.94, "e": 3.66e-5, "n": 11, "it": [{"r": 2.0}, {"r": 1.0}]}}
    page = mod.ROOT / "docs" / "learning.md"
    head = "<!-- cncilc-json: r = run x -->\n"
    text = head + ("0.123<!-- =r.a --> −96.9<!-- =r.b --> 3.66e-5<!-- =r.e --> 11<!-- =r.n --> "
                   "−50.0<!-- =pct(r.it[1].r, r.it[0].r) -->")
    new, drifted = mod.figures(page, text, cache)
    assert drifted == []
    assert new == text                                          # all agree: the page is kept as it is
    stale = head + "0.130<!-- =r.a --> −96<!-- =r.b --> 3.1e-5<!-- =r.e --> 12<!-- =r.n -->"
    new, drifted = mod.figures(page, stale, cache)
    assert len(drifted) == 4                                    # a count is exact, not within 2 units
    assert new == head + "0.123<!-- =r.a --> −97<!-- =r.b --> 3.7e-5<!-- =r.e --> 11<!-- =r.n -->"
    assert mod.fmt_like(mod.FIG.search("+2.716<!-- =x -->"), 2.7) == "+2.700"
    assert mod.fmt_like(mod.FIG.search("−1.711<!-- =x -->"), -1.8) == "−1.800"
    assert mod.fmt_like(mod.FIG.search("4.12e-06<!-- =x -->"), 4.2e-6) == "4.20e-06"
    assert mod.fmt_like(mod.FIG.search("−1.2e−05<!-- =x -->"), -1.3e-5) == "−1.3e−05"
    assert mod.fmt_like(mod.FIG.search("−0.02<!-- =x -->"), -0.001) == "0.00"     # no minus on a zero
    assert mod.fmt_like(mod.FIG.search("+0.5<!-- =x -->"), -0.01) == "+0.0"


def test_the_api_examples_run(tmp_path, monkeypatch):
    import re
    import shutil

    text = (ROOT / "docs" / "api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 6          # reading, reference, running, measuring, learning, identifying
    for sub in ("gcode_samples", "configs"):
        shutil.copytree(ROOT / sub, tmp_path / sub)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for code in blocks:
        exec(compile(code, "docs/api.md", "exec"), ns)   # the page's own examples
    assert (tmp_path / "saddle.learned" / "saddle.iter3.nc").exists()


def test_the_configuration_reference_is_what_the_code_says():
    # one source for every key's meaning, unit, range and default: the line that validates it
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "config_reference.py"), "--check"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    from cnc_ilc.config import default_config_text
    from cnc_ilc.config.reference import key_specs

    texts = [(default_config_text(), "bc5")] + [(p.read_text(), str(p)) for p in (ROOT / "configs").glob("*.yaml")]
    specs = key_specs(texts)
    assert [k for k, s in specs.items() if not s["doc"]] == []               # every key says what it is
    assert specs["axes.<AXIS>.kv_1_s"]["kind"] == "number in (0, 2000]"
    assert specs["ilc.alpha"]["default"] == 0.5
    for key in ("controller.pid.<AXIS>.kp", "controller.task_frame.ismc.g_1_s", "kinematics.x_offset"):
        assert key in specs                                                  # every controller, both chains


def test_the_reproduction_tables_in_the_docs_are_a_fresh_reproduction(tmp_path):
    # make reproduce-paper writes them into docs/reproducing.md; a drifted one fails here
    for mod in ("cnc_ilc.experiments.reproduce", "cnc_ilc.experiments.reproduce_zhao"):
        paper = ["paper"] if mod == "cnc_ilc.experiments.reproduce" else []
        args = [sys.executable, "-m", mod, *paper, "--out", str(tmp_path)]
        subprocess.run(args, check=True, capture_output=True, cwd=ROOT)
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "docs_outputs.py"), "--check-tables", str(tmp_path)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    page = (ROOT / "docs" / "reproducing.md").read_text()
    assert page.count("<!-- cncilc-table: ") == 8
