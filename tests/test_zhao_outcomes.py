"""The outcomes issue 7 asks for, on configs/micromill.yaml ([Z] Tables 5–6, the circle, ch. 4).

Simulations of a model, not [Z]'s hardware: the assertions are the shape and
ordering the issue names (PID within ×2 of [Z]'s row; DSMCC at most 0.3 × PID;
the Frenet frame flips and the optimal frame does not; substitute error with
ISMC at most 0.25 × linear error without it).
"""

from __future__ import annotations

import pytest

from cnc_ilc.experiments.reproduce_zhao import CH4, STEP_X, TABLE5, TABLE6, WIDE_BOUND, run_case

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(("sample", "paper"), [("guitar", TABLE5), ("dogbone", TABLE6)])
@pytest.mark.parametrize("feed", [1200, 1800])
def test_planar_tables(sample, paper, feed):
    pid = run_case(sample, feed, ("controller.type=pid",)).metrics
    ds = run_case(sample, feed, ("controller.type=dsmcc",)).metrics
    z = paper[(feed, "pid")][0]
    assert z / 2 <= pid["eps_p_max_um"] <= 2 * z
    assert ds["eps_p_max_um"] <= 0.3 * pid["eps_p_max_um"]


def test_dsmcc_rejects_the_step_at_the_config_defaults():
    # issue 20 §3: with the one-step-delayed disturbance estimate (controller.dsmcc.disturbance_cutoff_hz,
    # 100 Hz in micromill.yaml) and the default ±0.4 V bound, [Z]'s DSMCC "unaffected by the 3 V step
    # apart from transients": measured std 0.48 against PID's 3.01 µm (0.16; 0.95 without the estimate)
    pid = run_case("circle", None, (STEP_X, "controller.type=pid")).metrics
    ds = run_case("circle", None, (STEP_X, "controller.type=dsmcc")).metrics
    assert ds["eps_p_std_um"] <= 0.3 * pid["eps_p_std_um"]
    off = run_case("circle", None, (STEP_X, "controller.type=dsmcc", "controller.dsmcc.disturbance_cutoff_hz=0"))
    assert off.metrics["eps_p_std_um"] > 0.3 * pid["eps_p_std_um"]        # [Z]'s law alone: 0.95
    # case A (nominal): max 0.68 against PID's 6.51 µm (0.10)
    pid_a = run_case("circle", None, ("controller.type=pid",)).metrics
    ds_a = run_case("circle", None, ("controller.type=dsmcc",)).metrics
    assert ds_a["eps_p_max_um"] <= 0.3 * pid_a["eps_p_max_um"]


def test_circle_case_c_with_the_widened_bound():
    pid = run_case("circle", None, (STEP_X, "controller.type=pid")).metrics
    ds = run_case("circle", None, (STEP_X, "controller.type=dsmcc", *WIDE_BOUND)).metrics
    assert ds["eps_p_std_um"] <= 0.3 * pid["eps_p_std_um"]


def test_chapter4_frames_and_inner_loop():
    res = {}
    for _label, (frame, error, inner) in CH4:
        res[(frame, error, inner)] = run_case("dogbone3d", 1200, (
            "controller.type=task_frame", f"controller.task_frame.frame={frame}",
            f"controller.task_frame.error={error}", f"controller.task_frame.inner={inner}")).metrics
    frenet = res[("frenet", "linear", "none")]
    opt = res[("optimal", "linear", "none")]
    full = res[("optimal", "substitute", "ismc")]
    assert frenet["frame_cost_max"] > 1 or frenet["saturated_samples"] > 0
    assert opt["frame_cost_max"] <= 1e-3
    assert opt["saturated_samples"] == 0
    assert full["eps_p_max_um"] <= 0.25 * opt["eps_p_max_um"]


def test_silc_over_dsmcc_beats_both(tmp_path):
    from cnc_ilc.experiments.reproduce_zhao import silc_on_dsmcc

    md = silc_on_dsmcc(tmp_path, iters=6)
    rows = {line.split("|")[1].strip(): [float(x) for x in line.split("|")[2:6]]
            for line in md.splitlines() if line.startswith("| sILC over")}
    pid_first, pid_last = rows["sILC over pid"][:2]
    ds_first, ds_last = rows["sILC over dsmcc"][:2]
    assert ds_last < ds_first          # below DSMCC alone
    assert ds_last < pid_last          # below sILC over PID
    assert pid_last < pid_first
