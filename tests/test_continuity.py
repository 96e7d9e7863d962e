"""Figures that hold on any machine (issue 20): the pipeline is continuous in its input.

Two layers:

- a program moved by half a count of its 4 decimals (a seeded uniform ±0.5e-4 mm on every axis
  word) runs to nearly the same figures: ε_p RMS within 1 %, cycle time within 0.05 %;
- a learning run whose program differs by 1e-9 mm on every coordinate (far more than the last-bit
  differences between two CPUs, and seeded, so it is the same on every machine) ends with the same
  stop reason after the same number of iterations, with every figure within 0.1 %.

The whole learning suite also runs under ``--perturb-mm 1e-9`` and under ``NUMBA_CPU_NAME=generic``
in ``.ci/run`` (see ``tests/conftest.py``).
"""

from __future__ import annotations

import itertools
import json
import re

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.ilc.compensate import compensate

from .conftest import SAMPLES
from .conftest import ok as _ok

_WORD = re.compile(r"([XYZABC])(-?\d+\.?\d*)")


def perturb_program(src, dst, amp: float, seed: int, decimals: int = 10):
    """Write ``src`` with every axis word moved by a seeded uniform amount in [-amp, amp] (the word's
    unit: mm, or degrees on a rotary axis), to ``decimals`` decimals."""
    rng = np.random.default_rng(seed)
    out = []
    for ln in src.read_text().splitlines():
        if ln.lstrip().startswith("(") or not re.match(r"\s*(G0|G1|X|Y|Z|B|C)", ln):
            out.append(ln)
            continue
        out.append(_WORD.sub(lambda m: f"{m.group(1)}{float(m.group(2)) + rng.uniform(-amp, amp):.{decimals}f}", ln))
    dst.write_text("\n".join(out) + "\n")
    return dst


def _run(runner, path, *extra):
    return json.loads(_ok(runner.invoke(main, ["run", str(path), "--json", "--quiet", *extra])).stdout)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["saddle", "butterfly"])
def test_half_a_count_moves_the_run_by_little(runner, tmp_path, name):
    base = _run(runner, SAMPLES / f"{name}.nc")
    for seed in (1, 2):
        moved = perturb_program(SAMPLES / f"{name}.nc", tmp_path / f"{name}_{seed}.nc", 0.5e-4, seed)
        d = _run(runner, moved)
        assert d["eps_p_rms_um"] == pytest.approx(base["eps_p_rms_um"], rel=0.01), seed
        assert d["cycle_time_s"] == pytest.approx(base["cycle_time_s"], rel=5e-4), seed


#: bc5's measurement chain and its programs' words: a count of its linear scales (0.1 µm) and of a
#: 4-decimal C word at the saddle's 67 mm radius (1e-4° = 0.117 µm at the tip); a count of its rotary
#: encoders (2.13 µrad) and of a 4-decimal rotary word (1.75 µrad)
COUNT_UM, COUNT_RAD = 0.1 + 0.117, 2 * np.pi / 2949120 + np.radians(1e-4)
#: an ideal chain: no encoder counts (the rotary ones at 2**30 a turn, 5.9 nrad), words to 8 decimals
IDEAL = ([f"axes.{a}.encoder_res_mm=0" for a in "XYZ"] + [f"axes.{a}.encoder_counts_rev=1073741824" for a in "BC"]
         + ["decimals=8"])


def _same_outcome(a, b, rel: float, count: bool):
    """Two learning results: same stop reason, iteration count and best iteration; every figure
    within ``rel``, or (``count``) a maximum within a count (:data:`COUNT_UM`, :data:`COUNT_RAD`) and
    an RMS within 2 %."""
    assert re.sub(r"[\d.]+", "#", a.stop) == re.sub(r"[\d.]+", "#", b.stop)
    assert len(a.iterations) == len(b.iterations)
    # the best iteration: the same, or one whose run is as good within the tolerance (where ε_p RMS
    # plateaus, as tracking ILC's does on the butterfly from iteration 5, 1.055–1.057 µm, the index of
    # the least of near-equal values is no outcome)
    ra, rb = ([it.metrics.eps_p_rms_um for it in r.iterations] for r in (a, b))
    tol = 0.02 if count else rel
    assert rb[a.best_iter] <= (1 + tol) * rb[b.best_iter]
    assert ra[b.best_iter] <= (1 + tol) * ra[a.best_iter]
    for ia, ib in zip(a.iterations, b.iterations, strict=True):
        for key, cnt in (("eps_p_max_um", COUNT_UM), ("eps_p_rms_um", None), ("eps_o_max_rad", COUNT_RAD),
                         ("eps_o_rms_rad", None)):
            x, y = ia.metrics[key], ib.metrics[key]
            if count and cnt is not None:
                assert abs(x - y) <= max(rel * abs(y), cnt), (ia.iter, key, x, y)
            else:
                assert x == pytest.approx(y, rel=0.02 if count else rel), (ia.iter, key, x, y)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "method", "iters", "chain"), [
    ("saddle", "silc", 3, "ideal"), ("butterfly", "tracking", 7, "ideal"), ("saddle", "model-silc", 2, "ideal"),
    ("saddle", "silc", 3, "bc5"), ("butterfly", "tracking", 4, "bc5"), ("saddle", "model-silc", 2, "bc5")])
def test_a_learning_run_does_not_hang_on_a_last_bit(tmp_path, name, method, iters, chain):
    """1e-9 mm on every coordinate, seeded: far more than the last-bit differences between two CPUs.

    On an ideal chain (no encoder counts, 8-decimal words) every figure agrees within 0.1 %: the
    planner, the knots, the noise and the laws' limits follow their input continuously. Two
    quantisers remain on bc5, and both are the machine's and the format's, not the pipeline's:

    - its encoders count 0.1 µm and 2.1 µrad. A reading within 1e-9 mm of a count's edge flips, the
      loop answers with a transient of a tenth of a count, which flips readings beside it, and the
      two runs' counts part locally;
    - its programs' words have 4 decimals: a learned word within 1e-9 of a rounding edge is written
      one count apart (1e-4° of C is 0.117 µm at the saddle's tip).

    A maximum then moves by up to about a count of each (measured: ε_o MAX of tracking 2.9 µrad) and
    an RMS by up to 1 %. Last-bit differences between CPUs (1e-13 mm) meet an edge about once in
    10**9 readings or words.

    Tracking ILC on the butterfly is compared over 4 iterations on bc5: from iteration 5 its whole step
    would ask C for 1.17 × its acceleration at a body notch, it takes the part that fits (λ 0.078, then
    under 0.01) and stops learning there, and where it stops (1.003 or 1.056 µm) answers the counts'
    flips. On the ideal chain the same 7 iterations agree within 0.1 %.
    """
    cfg = load_config(None, IDEAL if chain == "ideal" else [])
    src = SAMPLES / f"{name}.nc"
    moved = perturb_program(src, tmp_path / f"{name}.nc", 1e-9, 7, decimals=12)
    a = compensate(str(src), cfg, method=method, iters=iters, out_dir=tmp_path / "a")
    b = compensate(str(moved), cfg, method=method, iters=iters, out_dir=tmp_path / "b")
    _same_outcome(a, b, 1e-3, count=chain == "bc5")


def test_knot_windows_cut_each_window_into_equal_parts_of_its_measure():
    # each window [a, b] holds ceil(its knot measure) knots, equally spaced in that measure, the last at b
    from cnc_ilc.ilc.learned import _knots_in_windows

    rng = np.random.default_rng(11)
    for K in (2, 3, 65, 1000, 8108):
        dens = rng.uniform(1 / 400, 1, K - 1)
        ends = np.unique(np.concatenate([np.arange(0, K - 1, 64), [K - 1]]))
        x = _knots_in_windows(dens, ends)
        N = np.concatenate([[0.0], np.cumsum(dens)])
        Nx = np.interp(x, np.arange(K), N)
        assert x[0] == 0.0
        assert x[-1] == K - 1
        for a, b in itertools.pairwise(ends):
            inside = Nx[(x > a) & (x <= b)]
            n = max(int(np.ceil(N[b] - N[a] - 1e-9)), 1)
            assert len(inside) == n, (K, a)
            np.testing.assert_allclose(np.diff(np.concatenate([[N[a]], inside])), (N[b] - N[a]) / n, rtol=1e-9)


def test_knots_keep_the_polyline_within_the_tolerance_of_every_sample():
    # seeded random smooth paths with a bend of their own: every sample within tol of its span's chord
    from cnc_ilc.ilc.learned import _span_deviation, place_knots

    rng = np.random.default_rng(5)
    for _ in range(5):
        K = 3000
        u = np.linspace(0, 1, K)
        P = np.column_stack([60 * u, 5 * np.sin(rng.uniform(2, 8) * u), 1e-3 * np.sin(rng.uniform(50, 200) * u)])
        ang = 0.3 * np.sin(rng.uniform(1, 6) * u)
        O = np.column_stack([np.sin(ang), np.zeros(K), np.cos(ang)])
        x = place_knots(P, O, 5e-5, 5e-7, 400)
        dp, do = _span_deviation(P, O, x)
        assert dp.max() <= 5e-5
        assert do.max() <= 5e-7
        assert len(x) < K                                    # it does reduce
