"""``cncilc linuxcnc config|run|predict``: LinuxCNC in the loop."""

from __future__ import annotations

import click

from .options import (
    Group,
    InputFile,
    OutputFile,
    config_from,
    config_opt,
    echo_json,
    interpreter_opt,
    load_program,
    overwrite_opt,
    refuse_existing,
    set_opt,
)


@click.group("linuxcnc", cls=Group)
def linuxcnc():
    """A LinuxCNC machine for a cncilc config, and programs run on it headless.

    \b
    Examples:
      cncilc linuxcnc config configs/bc5.yaml -o lcnc-bc5
      cncilc linuxcnc run gcode_samples/saddle.nc --ini lcnc-bc5/bc5.ini -o saddle-lcnc.csv
      cncilc run gcode_samples/saddle.nc --log saddle-lcnc.csv
      cncilc linuxcnc predict gcode_samples/saddle.nc -o saddle-pred.csv
    """


@linuxcnc.command("config")
@click.argument("config_path", metavar="CONFIG.yaml", type=InputFile())
@set_opt
@click.option("-o", "--out-dir", "out_dir", required=True, type=click.Path(file_okay=False),
              help="The directory the machine goes into (created).")
@click.option("--hal-only", is_flag=True, help="Write only cncilc-sampler.hal, the sampler part, for your own machine.")
@click.option("--json", "as_json", is_flag=True, help="Print the files written as JSON.")
@overwrite_opt
def config_cmd(config_path, sets, out_dir, hal_only, as_json):
    """Write a LinuxCNC machine for CONFIG.yaml: INI, HAL, drives and the sampler.

    The kinematics are the config's (trivkins; xyzbc-trt-kins / xyzac-trt-kins with its geometry,
    switched to TCP by M428 and back by M429), the joint and axis limits and the servo period its
    own, and each joint's drive is cncilc_drive, cncilc's cascade position loop and axis plant,
    compiled with halcompile (package linuxcnc-uspace-dev) unless --hal-only.
    """
    from ..linuxcnc.machine import drive_module, write_machine

    cfg = config_from(config_path, sets)
    from pathlib import Path

    if Path(out_dir).is_dir():                # the machine's files, or another machine's
        refuse_existing(*sorted(Path(out_dir).iterdir()))
    wm = write_machine(cfg, out_dir, hal_only=hal_only)
    if not hal_only:
        drive_module()
    files = {"sampler_hal": str(wm.sampler_hal), "columns": list(wm.columns)}
    if not hal_only:
        files = {"ini": str(wm.ini), "hal": str(wm.hal), **files}
    if as_json:
        echo_json(files)
    else:
        for k, v in files.items():
            click.echo(f"{k:12s} {', '.join(v) if isinstance(v, list) else v}")


@linuxcnc.command("run")
@click.argument("program", type=InputFile())
@click.option("--ini", "ini", required=True, type=InputFile(),
              help="The LinuxCNC machine (an INI written by cncilc linuxcnc config).")
@overwrite_opt
@click.option("-o", "--output", "output", required=True, type=OutputFile(),
              help="The log to write (CSV: t_s, program_line, <AXIS>_ref_*, <AXIS>_act_*).")
@click.option("--timeout", "timeout_s", type=click.FloatRange(1, 86400), default=3600.0, show_default=True,
              help="The longest the program may run, s.")
@click.option("--json", "as_json", is_flag=True, help="Print the run's figures as JSON.")
def run_cmd(program, ini, output, timeout_s, as_json):
    """Run PROGRAM on LinuxCNC headless and write its log at the servo rate.

    Starts LinuxCNC, resets the estop, turns the machine on, homes, runs the program, waits for
    it, writes the log and shuts LinuxCNC down. LinuxCNC's errors (soft limits, the interpreter)
    are one line, exit 2, nothing written.
    """
    from ..linuxcnc.runner import run_program

    r = run_program(program, ini, output, timeout_s, protect=(program, ini))
    out = {"log": str(r.log), "rows": r.rows, "program_s": round(r.program_s, 3), "wall_s": round(r.wall_s, 3),
           "overhead_s": round(r.wall_s - r.program_s, 3)}
    if as_json:
        echo_json(out)
    else:
        click.echo(f"wrote {r.log} ({r.rows} rows); program {r.program_s:.3f} s, "
                   f"LinuxCNC start and stop {r.wall_s - r.program_s:.3f} s")


@linuxcnc.command("predict")
@click.argument("program", type=InputFile())
@config_opt
@set_opt
@overwrite_opt
@click.option("-o", "--output", "output", required=True, type=OutputFile(),
              help="The CSV to write: t_s, program_line, <AXIS>_ref_* (LinuxCNC's log columns).")
@click.option("--json", "as_json", is_flag=True, help="Print the prediction's figures as JSON.")
@interpreter_opt
def predict_cmd(program, config, sets, output, as_json, interpreter):
    """Write what LinuxCNC commands for PROGRAM on the machine `linuxcnc config` writes for the
    config: its joints' motor-pos-cmd at every servo period, from the first move on, by LinuxCNC
    2.9's trajectory planner restated (feed.planner: linuxcnc). Compare it with a log of
    `linuxcnc run`: the two agree period for period, but for the task's latency of one to three
    periods after a dwell or an M code, which varies from run to run.
    """
    import numpy as np

    from ..io import atomic_output
    from ..linuxcnc.canon import predict
    from ..units import display_scale, display_unit

    cfg, prog = load_program(config, program, None, sets, interpreter=interpreter)
    pred = predict(prog, cfg)
    names = cfg.axis_names
    cols = ["t_s", "program_line", *[f"{a}_ref_{display_unit(a)[0]}" for a in names]]
    body = np.column_stack([pred.t, pred.line, pred.q * display_scale(names)])
    with atomic_output(output, (program,)) as tmp:
        np.savetxt(tmp, body, delimiter=",", header=",".join(cols), comments="",
                   fmt=["%.6f", "%d"] + ["%.9f"] * len(names))
    out = {"prediction": str(output), "rows": len(body), "cycle_time_s": round(pred.cycle_time_s, 6)}
    if as_json:
        echo_json(out)
    else:
        click.echo(f"wrote {output} ({len(body)} rows); LinuxCNC's planner takes {pred.cycle_time_s:.3f} s "
                   f"from the first move to the last")
