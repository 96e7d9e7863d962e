"""``feed.planner: linuxcnc``: a run predicted as LinuxCNC would make it.

LinuxCNC's planner, restated (:func:`.canon.predict`), gives the joints LinuxCNC commands for the
program; cncilc's plant and controller follow them from rest at the machine's home (the
``cncilc_drive`` of ``cncilc linuxcnc config`` steps the same equations); and the result is
measured as a LinuxCNC log of it would be (:func:`cnc_ilc.contour.logs.measure_log_data`): placed on the
program's path by its commanded positions, against the path cncilc plans for the program. So
``run`` predicts what ``linuxcnc run`` then ``run --log`` measure, and ``compensate`` learns in
the simulator as ``compensate --linuxcnc`` learns on LinuxCNC.
"""

from __future__ import annotations

import numpy as np

from .canon import predict


def predicted_run(program, cfg, machine, ref, desired, progress=None):
    """The :class:`~cnc_ilc.contour.measure.RunResult` of ``program`` run on the LinuxCNC machine for ``cfg``,
    predicted, measured against ``desired`` (the program's own reference ``ref`` by default)."""
    from ..contour.logs import Log, measure_log_data
    from ..servo.loop import run_key, simulate

    pred = predict(program, cfg)
    key = run_key(program.iteration, 0) if cfg.sim.noise else None
    sim = simulate(np.ascontiguousarray(pred.q), cfg, progress=progress, run_key=key)
    # LinuxCNC's sampler reads each period's motor-pos-fb after the drive has stepped on that
    # period's motor-pos-cmd (motion, the drives, then the sampler, in one servo thread); cncilc's
    # loop reads the encoder before the step: its next row is what LinuxCNC logs beside the command
    q_act, q_ref, sat = sim.q_act[1:], sim.q_ref[:-1], sim.saturated[:-1]
    n = len(q_act)
    Ts = cfg.feed.servo_period
    line = np.concatenate([pred.line, np.zeros(max(n - len(pred.line), 0), int)])[:n]   # idle: 0
    log = Log(np.arange(n) * Ts, q_act, q_ref, None, line, sat)
    res = measure_log_data(program, ref, desired or ref, log, program.path, cfg, machine)
    res.from_log = False
    res.sim_steps = sim.steps
    res.planner = "linuxcnc"
    return res
