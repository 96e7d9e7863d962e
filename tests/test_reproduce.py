"""`make reproduce-paper`'s pieces: a row per law beside [L]'s, and the RMS plot of every law."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from cnc_ilc import plot
from cnc_ilc.experiments import reproduce


def _rows(md: str) -> dict[str, list[str]]:
    """The first table of a reproduce markdown text, by row label: its cells."""
    out = {}
    for ln in md.split("% reduction")[0].splitlines():
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        if ln.startswith("| ") and not set(cells[0]) <= {"-"}:
            out[cells[0]] = cells[1:]
    return out


def test_table1_has_a_row_per_law_beside_the_paper(tmp_path):
    md = reproduce.table1(tmp_path)
    rows = _rows(md)
    law_rows = ["tracking ILC", "sILC", "model-based sILC (cncilc; not in [L])"]
    assert set(law_rows) <= set(rows)
    # [L] Table I's published sILC row stands beside cncilc's ([L] Table I: 2.399, 0.755 µm)
    assert rows["sILC"][0] == "2.399"
    assert rows["sILC"][2] == "0.755"
    # the model-based law is not in [L]: dashes there, its own figures beside them
    model = rows["model-based sILC (cncilc; not in [L])"]
    assert model[0::2] == ["–"] * 4
    ours = {r: [float(v) for v in rows[r][1::2]] for r in ["initial", *law_rows]}
    assert ours["model-based sILC (cncilc; not in [L])"][1] < ours["sILC"][1] < ours["initial"][1]
    for law in ("tracking", "silc", "model-silc"):
        assert (tmp_path / f"table1-{law}.txt").read_text().startswith(str(reproduce.ROOT))
    assert (tmp_path / "table1-rms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_rms_plot_has_a_log_axis_and_a_line_per_law(monkeypatch, tmp_path):
    def its(values):         # what plot_rms reads of compensate's Iteration rows
        return [SimpleNamespace(iter=k, metrics={"eps_p_rms_um": v}) for k, v in enumerate(values)]

    seen = {}

    def keep(fig, path, protect):
        seen["ax"] = fig.axes[0]

    monkeypatch.setattr(plot, "_save", keep)
    plot.plot_rms({"silc": its([4.0, 2.0, 1.0]), "model-silc": its([4.0, 0.2, 0.1])}, tmp_path / "x.png")
    ax = seen["ax"]
    assert ax.get_yscale() == "log"
    assert [ln.get_label() for ln in ax.get_lines()] == ["silc", "model-silc"]
    assert list(ax.get_lines()[1].get_ydata()) == pytest.approx([4.0, 0.2, 0.1])
