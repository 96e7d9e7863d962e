"""``cncilc sweep``: the Dask grid gives the rows the cells give one by one; reruns, failures, bad specs."""

from __future__ import annotations

import json

import pytest

from cnc_ilc.cli import main
from cnc_ilc.errors import ConfigError
from cnc_ilc.experiments.sweep import load_spec, read_results, run_cell, run_sweep

from .conftest import CONFIGS
from .conftest import ok as _ok


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture
def spec_path(tmp_path, runner):
    prog = tmp_path / "circle.nc"
    _ok(runner.invoke(main, ["sample", "circle", "-c", str(CONFIGS / "micromill.yaml"), "-o", str(prog)]))
    p = tmp_path / "sweep.yaml"
    p.write_text(f"config: {CONFIGS / 'micromill.yaml'}\nprograms: [circle.nc]\ncommand: run\n"
                 "grid:\n  controller.pid.X.kp: [400, 600]\n  axes.X.travel_mm: [[-50, 50], [-1, 1]]\n")
    return p


def test_sweep_on_a_local_cluster_equals_the_cells_one_by_one(spec_path, client, tmp_path):
    spec = load_spec(spec_path)
    out = tmp_path / "res.csv"
    rows = run_sweep(spec, out, client=client)
    alone = [run_cell(c) for c in spec.cells()]
    assert rows == alone
    assert len(rows) == 4
    ok = [r for r in rows if not r["error"]]
    bad = [r for r in rows if r["error"]]
    assert len(ok) == 2
    assert len(bad) == 2
    assert all("beyond its travel [-1, 1] mm" in r["error"] for r in bad)
    assert all(r["eps_p_max_um"] > 0 for r in ok)
    on_disk = read_results(out)
    assert set(on_disk) == {r["cell"] for r in rows}
    assert float(on_disk[ok[0]["cell"]]["eps_p_max_um"]) == ok[0]["eps_p_max_um"]   # repr: exact


def test_rerun_skips_the_cells_done(spec_path, tmp_path, client):
    spec = load_spec(spec_path)
    out = tmp_path / "res.csv"
    run_sweep(spec, out, client=client)
    first = out.read_bytes()
    calls = []

    class Spy:
        def submit(self, fn, cell, pure=False):
            calls.append(cell.key)
            return client.submit(fn, cell, pure=pure)
    run_sweep(spec, out, client=Spy())
    assert out.read_bytes() == first
    assert len(calls) == 2                                    # only the two failed cells ran again
    assert all("-1, 1" in k for k in calls)


def test_sweep_cli_json_and_csv(spec_path, tmp_path, runner):
    out = tmp_path / "r.csv"
    res = _ok(runner.invoke(main, ["sweep", str(spec_path), "--workers", "2", "-o", str(out), "--json"]))
    rows = json.loads(res.stdout)
    assert [r["controller.pid.X.kp"] for r in rows] == ["400", "400", "600", "600"]
    assert out.read_text().splitlines()[0].startswith("cell,program,command,controller.pid.X.kp,axes.X.travel_mm")


@pytest.mark.parametrize(("text", "msg"), [
    ("programs: [x.nc]\n", "does not exist"),
    ("programs: [circle.nc]\nbogus: 1\n", "unknown key 'bogus'"),
    ("programs: [circle.nc]\ncommand: learn\n", "command: 'learn' is not one of run, compensate"),
    ("programs: [circle.nc]\ngrid: {ilc.alpha: [0.5, 9]}\n", "ilc.alpha"),
    ("programs: [circle.nc]\ncommand: run\noptions: {iters: 2}\n", "options.iters: not an option of run"),
])
def test_bad_specs_are_refused_before_any_task(tmp_path, runner, text, msg):
    (tmp_path / "circle.nc").write_text("G21 G90 G94\nG1 X1 F100\nM30\n")
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=msg.replace("[", r"\[").replace(".", r"\.")):
        load_spec(p)
    res = runner.invoke(main, ["sweep", str(p)])
    assert res.exit_code == 2
    assert res.stderr.startswith("cncilc: error: ")
