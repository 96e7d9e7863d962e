"""``cncilc run``: a program simulated, or a controller's log of it measured."""

from __future__ import annotations

import click

from .options import (
    Command,
    InputFile,
    OutputFile,
    Progress,
    emit,
    jobs_opt,
    load_program,
    machine_options,
    overwrite_opt,
    two_logs,
)


@click.command(cls=Command)
@click.argument("program", type=InputFile())
@machine_options()
@click.option("--feed-override", "feed_override", type=click.FloatRange(1, 1000), default=100.0,
              show_default=True, help="Feed override, percent of every programmed F.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--trace", "trace", type=OutputFile(), default=None,
              help="Write one CSV row per servo sample (columns: docs/reference.md, '--trace columns').")
@overwrite_opt
@click.option("--plot", "plot", type=OutputFile(), default=None,
              help="Write a PNG of the contour errors against arc length.")
@click.option("--log", "log", type=InputFile(), multiple=True,
              help="Measure a real machine's log of this program instead of simulating; given twice "
                   "(two runs of the program), also the noise floor they measure.")
@click.option("--original", "original", type=InputFile(), default=None,
              help="The part program to measure against (default: a compensated program's source, "
                   "named in its header; a plain program: itself).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@jobs_opt
def run(program, config, sets, controller, coords, interpreter, feed_override, as_json, trace, plot, log, original,
        quiet, jobs):
    """Simulate the servo loops on a program and report its contour errors ([L] §II).

    With --log, the axes' positions come from a controller log of a real run
    (CSV or halsampler text, columns as for `learn`) and nothing is simulated.

    \b
    Example:
      cncilc run gcode_samples/saddle.nc --trace saddle.csv --plot saddle.png
      cncilc run gcode_samples/saddle.nc --log saddle.csv --json
      cncilc run gcode_samples/saddle.nc --set sim.noise.seed=2 --trace saddle-b.csv
      cncilc run gcode_samples/saddle.nc --log saddle.csv --log saddle-b.csv
    """
    from ..gcode.programs import read
    from ..ilc.compensate import original_of

    cfg, prog = load_program(config, program, coords, sets, controller, interpreter)
    src = original_of(program, original)
    orig = None if src is None else read(src, cfg, prog.coords)
    if feed_override != 100.0:
        prog = prog.with_feed_scale(feed_override / 100.0)
    if log:
        _run_log(prog, orig, two_logs(log), cfg, program, trace, plot, as_json)
        return
    from ..run.stream import stream_program

    bar = Progress(0, "simulating", quiet)
    try:
        if bar.bar is not None:       # the total at the programmed feeds, without sampling anything
            from ..machine.kinematics import Machine
            from ..reference.feed import programmed_time

            machine = Machine(cfg.kinematics)
            total = sum(programmed_time(prog, k, machine) for k in range(len(prog.contours)))
            bar.close()
            bar = Progress(total / cfg.feed.servo_period, "simulating", quiet)
        res = stream_program(prog, cfg, progress=bar, jobs=jobs, trace=trace, original=orig)
    finally:
        bar.close()
    _report_run(res, program, None, plot, as_json, streamed_trace=trace)


def _run_log(prog, orig, logs, cfg, program, trace, plot, as_json) -> None:
    """``run --log``: measure a real machine's log of ``prog`` against ``orig`` (or itself); with a
    second log, the noise floor the two measure."""
    from ..contour.logs import measure_log
    from ..errors import GcodeError
    from ..machine.kinematics import Machine
    from ..machine.limits import check_contour_pairs
    from ..reference.feed import build_reference

    machine = Machine(cfg.kinematics)
    ref = build_reference(prog, cfg, machine)
    if not ref.contours:
        raise GcodeError(program, 0, "no feed move (G01) moves the tool tip: nothing to measure")
    desired = ref if orig is None else build_reference(orig, cfg, machine)
    if orig is not None:
        check_contour_pairs(program, len(ref.contours), orig.path, len(desired.contours))
    res = measure_log(prog, ref, desired, logs[0], cfg, machine)
    if len(logs) == 2:
        from ..ilc.compensate import logs_floor

        res.floor = logs_floor(res, measure_log(prog, ref, desired, logs[1], cfg, machine), *logs)
    res.measured_against = orig.path if orig is not None else None
    _report_run(res, program, trace, plot, as_json)


def _report_run(res, program, trace, plot, as_json, streamed_trace=None) -> None:
    """The run's trace and plot written (``streamed_trace``: a trace the streamed run wrote
    already), then its table and each file written (``wrote …``), or its JSON."""
    if trace:
        res.to_csv(trace)
    if plot:
        from ..plot import plot_run

        plot_run(res, plot, protect=(program,))
    emit(res, as_json)
    if not as_json:                        # the JSON is the run's, whichever file it was written to
        for path, what in ((trace or streamed_trace, "trace"), (plot, "plot")):
            if path:
                click.echo(f"wrote {path} ({what})")
