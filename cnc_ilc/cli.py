"""The ``cncilc`` command line: parses arguments, calls the library, prints.

Every :class:`~cnc_ilc.errors.CncIlcError` becomes one line on stderr and exit
code 2; nothing else is caught.
"""

from __future__ import annotations

import json
import sys

import click

from . import __version__
from .errors import CncIlcError, LimitError


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except CncIlcError as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            click.echo(f"cncilc: error: {msg}", err=True)
            ctx.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="cncilc")
def main():
    """Reduce five-axis contour errors by learning from repeated runs (sILC).

    \b
    Examples:
      cncilc sample saddle -o saddle.nc
      cncilc inspect saddle.nc --json
      cncilc run saddle.nc --trace saddle.csv
      cncilc compensate saddle.nc --iters 7
    """


_config_opt = click.option("-c", "--config", "config", type=click.Path(dir_okay=False),
                           default=None, help="Machine YAML (default: embedded bc5.yaml).")
_set_opt = click.option("--set", "sets", multiple=True, metavar="KEY.PATH=VALUE",
                        help="Override one config value (repeatable), validated as in the YAML; "
                             "e.g. --set controller.type=pid --set sim.noise.enabled=false.")


def _controller_choices() -> list[str]:
    from .servo.controllers import REGISTRY

    return list(REGISTRY)


def _law_choices() -> list[str]:
    from .laws import REGISTRY

    return list(REGISTRY)


def _method_help() -> str:
    from .laws import REGISTRY

    return "Learning law (default: ilc.method): " + "; ".join(f"{n}: {law.summary}" for n, law in REGISTRY.items())


def _model_users() -> str:
    from .laws import model_laws

    return ", ".join(model_laws())


_model_config_opt = click.option("--model-config", "model_config", type=click.Path(exists=True, dir_okay=False),
                                 default=None, help=f"The config a model-based law ({_model_users()}) simulates "
                                                    "(default: the machine's own, -c with its --set).")
_model_set_opt = click.option("--model-set", "model_sets", multiple=True, metavar="KEY.PATH=VALUE",
                              help="Override one value of the learning model only (repeatable; "
                                   f"{_model_users()}), e.g. --model-set axes.X.inertia=650.")


def _model(config, sets, model_config, model_sets):
    """The learning model's config, or None for the machine's own."""
    if model_config is None and not model_sets:
        return None
    base, base_sets = (model_config, ()) if model_config is not None else (config, tuple(sets))
    return _config(base, base_sets + tuple(model_sets))


_controller_opt = click.option("--controller", "controller", type=click.Choice(_controller_choices()),
                               default=None, help="Servo controller (sets controller.type; default from "
                                                  "the config).")


def _config(config, sets=(), controller=None, interpreter=None):
    from .config import load_config

    sets = tuple(sets) + ((f"controller.type={controller}",) if controller else ())
    sets += (f"gcode.interpreter={interpreter}",) if interpreter else ()
    return load_config(config, sets)


def _jobs_callback(_ctx, _param, value):
    if value is None:
        from .parallel import default_jobs

        return default_jobs()
    return value


_jobs_opt = click.option("-j", "--jobs", "jobs", type=click.IntRange(1, 1024), default=None,
                         callback=_jobs_callback,
                         help="Worker processes for the contours (default: all cores); results do not "
                              "depend on it.")

_interpreter_opt = click.option(
    "--interpreter", type=click.Choice(["native", "linuxcnc"]), default=None,
    help="Read the program with cncilc's reader (native) or LinuxCNC's own interpreter (linuxcnc: "
         "O-words, # parameters, cutter compensation, offsets, canned cycles); sets "
         "gcode.interpreter, default from the config.")

_coords_opt = click.option("--coords", type=click.Choice(["axis", "tcp"]), default=None,
                           help="Read X Y Z as joints (axis) or as the tool tip (tcp); "
                                "default from the config.")


def _load(config, program_path, coords, sets=(), controller=None, interpreter=None):
    from .programs import read

    cfg = _config(config, sets, controller, interpreter)
    return cfg, read(program_path, cfg, coords)


def _echo_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2, sort_keys=False, allow_nan=False))


def _emit(result, as_json: bool) -> None:
    """A result object on stdout: one JSON object, or its text table."""
    if as_json:
        _echo_json(result.to_dict())
    else:
        click.echo(result.to_text())


def _sample_names() -> list[str]:
    from .samples import SAMPLES

    return list(SAMPLES)


@main.command()
@click.argument("name", type=click.Choice(_sample_names()))
@_config_opt
@_set_opt
@click.option("--feed", "feed", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Feed, mm/min (default: saddle 1000, butterfly 1500, guitar and dog bones 1200, "
                   "circle 2261.9467 = 37.699 mm/s).")
@click.option("--step", "step", type=click.FloatRange(min=0.001, max=10), default=None,
              help="Chord step between knots, mm (default: 0.5 saddle and butterfly, 0.1 guitar and "
                   "dog bones, 0.05 circle).")
@click.option("--radius", "radius", type=click.FloatRange(min=0.01, max=1000), default=2.0,
              show_default=True, help="Circle radius, mm (circle only).")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="Output file (default: stdout).")
def sample(name, config, sets, feed, step, radius, output):
    """Write a sample path as an axis-coordinate G01 program.

    saddle and butterfly are [L]'s five-axis paths (seed-notes §7); guitar,
    dogbone, dogbone3d and circle are [Z]'s micro-mill paths (README).

    \b
    Example:
      cncilc sample butterfly --feed 1500 -o gcode_samples/butterfly.nc
      cncilc sample guitar -c configs/micromill.yaml --feed 1800 -o guitar.nc
    """
    from .io import write_atomic
    from .samples import sample_program

    cfg = _config(config, sets)
    text = sample_program(name, cfg, feed, step, radius)
    if output:
        write_atomic(output, text)
    else:
        click.echo(text, nl=False)


@main.command()
@click.argument("program", type=click.Path(exists=True, dir_okay=False))
@_config_opt
@_set_opt
@_coords_opt
@_interpreter_opt
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@_jobs_opt
def inspect(program, config, sets, coords, interpreter, as_json, jobs):
    """Read a program, map it through the kinematics, and summarise its reference motion.

    \b
    Example:
      cncilc inspect gcode_samples/saddle.nc --json
      cncilc inspect boat.ngc -c bc-trt.yaml --coords tcp
    """
    from .report import inspect_program

    cfg, prog = _load(config, program, coords, sets, interpreter=interpreter)
    _emit(inspect_program(prog, cfg, jobs=jobs), as_json)


class _Progress:
    """A click progress bar on stderr, silent with --quiet or when stderr is not a terminal."""

    def __init__(self, total: int, label: str, quiet: bool):
        self.bar = None
        if not quiet and sys.stderr.isatty():
            self.bar = click.progressbar(length=max(int(total), 1), label=label, file=sys.stderr)
            self.bar.__enter__()

    def __call__(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


@main.command()
@click.argument("program", type=click.Path(exists=True, dir_okay=False))
@_config_opt
@_set_opt
@_controller_opt
@_coords_opt
@_interpreter_opt
@click.option("--feed-override", "feed_override", type=click.FloatRange(1, 1000), default=100.0,
              show_default=True, help="Feed override, percent of every programmed F.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--trace", "trace", type=click.Path(dir_okay=False), default=None,
              help="Write one CSV row per servo sample (columns in the README).")
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None,
              help="Write a PNG of the contour errors against arc length.")
@click.option("--log", "log", type=click.Path(exists=True, dir_okay=False), multiple=True,
              help="Measure a real machine's log of this program instead of simulating; given twice "
                   "(two runs of the program), also the noise floor they measure.")
@click.option("--original", "original", type=click.Path(exists=True, dir_okay=False), default=None,
              help="The part program to measure against (default: a compensated program's source, "
                   "named in its header; a plain program: itself).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_jobs_opt
def run(program, config, sets, controller, coords, interpreter, feed_override, as_json, trace, plot, log, original,
        quiet, jobs):
    """Simulate the servo loops on a program and report its contour errors ([L] §II).

    With --log, the axes' positions come from a controller log of a real run
    (CSV or halsampler text, columns as for `learn`) and nothing is simulated.

    \b
    Example:
      cncilc run gcode_samples/saddle.nc --trace saddle.csv --plot saddle.png
      cncilc run saddle.nc --log machine-run.csv --json
      cncilc run saddle.nc --log run-a.csv --log run-b.csv
    """
    from .compensate import original_of
    from .programs import read

    cfg, prog = _load(config, program, coords, sets, controller, interpreter)
    src = original_of(program, original)
    orig = None if src is None else read(src, cfg, prog.coords)
    if feed_override != 100.0:
        prog = prog.with_feed_scale(feed_override / 100.0)
    if log:
        _run_log(prog, orig, _two_logs(log), cfg, program, trace, plot, as_json)
        return
    from .stream import stream_program

    bar = _Progress(0, "simulating", quiet)
    try:
        if bar.bar is not None:       # the total at the programmed feeds, without sampling anything
            from .feed import programmed_time
            from .machine import Machine

            machine = Machine(cfg.kinematics)
            total = sum(programmed_time(prog, k, machine) for k in range(len(prog.contours)))
            bar.close()
            bar = _Progress(total / cfg.feed.servo_period, "simulating", quiet)
        res = stream_program(prog, cfg, progress=bar, jobs=jobs, trace=trace, original=orig)
    finally:
        bar.close()
    _report_run(res, program, None, plot, as_json)


def _two_logs(logs: tuple[str, ...]) -> tuple[str, ...]:
    """One log, or two of the same program (the noise floor); more are refused."""
    if len(logs) > 2:
        raise CncIlcError(f"--log was given {len(logs)} times: give one log, or two logs of the same "
                          f"program (their difference measures the noise floor)")
    return logs


def _run_log(prog, orig, logs, cfg, program, trace, plot, as_json) -> None:
    """``run --log``: measure a real machine's log of ``prog`` against ``orig`` (or itself); with a
    second log, the noise floor the two measure."""
    from .errors import GcodeError
    from .feed import build_reference
    from .limits import check_contour_pairs
    from .logs import measure_log
    from .machine import Machine

    machine = Machine(cfg.kinematics)
    ref = build_reference(prog, cfg, machine)
    if not ref.contours:
        raise GcodeError(program, 0, "no feed move (G01) moves the tool tip: nothing to measure")
    desired = ref if orig is None else build_reference(orig, cfg, machine)
    if orig is not None:
        check_contour_pairs(program, len(ref.contours), orig.path, len(desired.contours))
    res = measure_log(prog, ref, desired, logs[0], cfg, machine)
    if len(logs) == 2:
        from .compensate import logs_floor

        res.floor = logs_floor(res, measure_log(prog, ref, desired, logs[1], cfg, machine), *logs)
    res.measured_against = orig.path if orig is not None else None
    _report_run(res, program, trace, plot, as_json)


def _report_run(res, program, trace, plot, as_json) -> None:
    if trace:
        res.to_csv(trace)
    if plot:
        from .plot import plot_run

        plot_run(res, plot, protect=(program,))
    _emit(res, as_json)


@main.command()
@click.argument("program", type=click.Path(exists=True, dir_okay=False))
@_config_opt
@_set_opt
@_controller_opt
@_coords_opt
@_interpreter_opt
@click.option("--iters", type=click.IntRange(0, 100), default=None,
              help="Learning iterations after the first run (default: ilc.iters, 7 in bc5.yaml).")
@click.option("--method", type=click.Choice(_law_choices()), default=None, help=_method_help())
@click.option("--alpha", type=click.FloatRange(0, 2, min_open=True), default=None,
              help="Learning rate (default: ilc.alpha, 0.5).")
@click.option("--out-dir", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Where the programs go (default: ./<stem>.cncilc/).")
@click.option("--target-um", "target_um", type=click.FloatRange(0, min_open=True), default=None,
              help="Stop once the tool-tip contour error MAX is at most this, µm.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None,
              help="PNG of the contour errors of every iteration against arc length.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_model_config_opt
@_model_set_opt
@_jobs_opt
@click.option("--linuxcnc", "lcnc_ini", type=click.Path(exists=True, dir_okay=False), default=None,
              metavar="MACHINE.ini",
              help="Run every iteration on this LinuxCNC machine (cncilc linuxcnc config) instead of the "
                   "simulator; its logs go beside the programs.")
def compensate(program, config, sets, controller, coords, interpreter, iters, method, alpha, out_dir, target_um,
               as_json, plot, quiet, model_config, model_sets, jobs, lcnc_ini):
    """Learn a compensated program by sILC and write one G-code program per iteration.

    Iteration K simulates DIR/<stem>.iter<K>.nc, the program with K learning
    updates (iteration 0: the original), measures it against the original path
    and writes DIR/<stem>.iter<K+1>.nc; the last program written has not been
    run. The input file is never touched. With noise on, the original is run
    twice: the table gives each iteration's repeatable error beside the noise
    floor, and the run stops once it is at the floor (ilc.floor_stop).

    \b
    Example:
      cncilc compensate gcode_samples/saddle.nc --iters 7 --plot saddle-silc.png
      cncilc compensate gcode_samples/butterfly.nc --method tracking --iters 6
    """
    from .compensate import compensate as run_compensate

    cfg = _config(config, sets, controller, interpreter)
    runner = None
    if lcnc_ini is not None:
        from pathlib import Path

        from .linuxcnc.loop import LinuxcncRunner

        runner = LinuxcncRunner(Path(lcnc_ini).resolve())
    n = (cfg.ilc.iters if iters is None else iters) + 1
    bar = _Progress(n, "learning", quiet)
    try:
        res = run_compensate(program, cfg, method=method, iters=iters, alpha=alpha,
                             out_dir=out_dir, target_um=target_um, coords=coords, progress=bar,
                             jobs=jobs, model=_model(config, sets, model_config, model_sets), runner=runner)
    except LimitError as err:                # refused: the iterations that ran, then the one-line error
        bar.close()
        if err.partial is not None:
            _compensate_out(err.partial, program, plot, as_json)
        raise
    finally:
        bar.close()
    _compensate_out(res, program, plot, as_json)


def _compensate_out(res, program: str, plot: str | None, as_json: bool) -> None:
    """``compensate``'s plot (if asked for) and its table or JSON on stdout."""
    if plot:
        from .plot import plot_curves

        plot_curves(res.curves, plot, title=f"{program}: {res.method}, alpha {res.alpha:g}",
                    protect=(program,))
    _emit(res, as_json)


@main.command()
@click.argument("original", type=click.Path(exists=True, dir_okay=False))
@click.option("--current", "current", type=click.Path(exists=True, dir_okay=False), required=True,
              help="The program that was run on the machine (iteration K).")
@click.option("--log", "log", type=click.Path(exists=True, dir_okay=False), multiple=True,
              help="The controller's log of that run (CSV or halsampler text), as for run --log; given "
                   "twice (two runs of --current), the step learns from the first and reports the "
                   "noise floor the two measure.")
@click.option("--trace", "old_trace", type=click.Path(), default=None, hidden=True,
              help="Former name of --log.")
@_config_opt
@_set_opt
@_coords_opt
@_interpreter_opt
@click.option("--method", type=click.Choice(_law_choices()), default=None, help=_method_help())
@click.option("--alpha", type=click.FloatRange(0, 2, min_open=True), default=None)
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), required=True,
              help="The next program (iteration K+1).")
@click.option("--json", "as_json", is_flag=True, help="Print the run's metrics as JSON.")
@click.option("--iteration", "iteration", type=click.IntRange(0, None), default=None,
              help="K, the iteration --current is (default: from its cncilc header, else from a name "
                   "like saddle.iter3.nc, else 0). model-silc's gain depends on it.")
@_model_config_opt
@_model_set_opt
def learn(original, current, log, old_trace, config, sets, coords, interpreter, method, alpha, output, as_json,
          iteration, model_config, model_sets):
    """One learning iteration from a real machine's log: measure it, write the next program.

    The log's columns are named in the config (trace.columns, trace.time);
    it may be sampled at another rate than the servo period and start early.

    \b
    Example:
      cncilc learn saddle.nc --current saddle.iter2.nc --log run2.csv -o saddle.iter3.nc
    """
    from .compensate import learn as run_learn

    if old_trace is not None:
        raise CncIlcError("learn reads the measured log with --log (as run --log does); "
                          "--trace is the CSV that run writes")
    if not log:
        raise CncIlcError("learn needs --log MEASURED.csv, the controller's log of the run of --current")
    logs = _two_logs(log)
    cfg = _config(config, sets, interpreter=interpreter)
    _, run = run_learn(original, current, logs[0], cfg, output, method=method, alpha=alpha,
                       coords=coords, iteration=iteration, model=_model(config, sets, model_config, model_sets),
                       second_log=logs[1] if len(logs) == 2 else None)
    if as_json:
        _echo_json({**run.to_dict(), "output": output})
    else:
        click.echo(run.to_text())
        click.echo(f"wrote {output}")


@main.command()
@click.argument("spec", type=click.Path(exists=True, dir_okay=False))
@click.option("--scheduler", "scheduler", default=None, metavar="ADDRESS",
              help="A running Dask distributed scheduler (default: a local cluster sized to the machine).")
@click.option("--workers", "workers", type=click.IntRange(1, 1024), default=None,
              help="Worker processes of the local cluster (default: all cores).")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="RESULTS.csv: rewritten after every cell; a rerun skips the cells done in it.")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as one JSON list.")
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None,
              help="PNG of eps_p RMS against the first grid key, a line per value of the second.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def sweep(spec, scheduler, workers, output, as_json, plot, quiet):
    """Run a grid of programs x config overrides x a command as Dask tasks, one row per cell.

    \b
    Example spec (sweep.yaml):
      programs: [gcode_samples/saddle.nc]
      command: compensate
      options: {iters: 3}
      grid: {ilc.alpha: [0.3, 0.5, 0.7], ilc.q_filter_cutoff_mm: [0.25, 0.5, 1.0]}
    \b
      cncilc sweep sweep.yaml -o results.csv --plot sweep.png
    """
    from pathlib import Path

    from .sweep import METRICS, load_spec, run_sweep

    sp = load_spec(spec)
    show = not quiet and sys.stderr.isatty()
    bar = click.progressbar(length=len(sp.cells()), label="cells", file=sys.stderr) if show else None
    state = {"n": 0}

    def progress(done, total):
        if bar is not None:
            bar.update(done - state["n"])
        state["n"] = done
    try:
        rows = run_sweep(sp, output, scheduler=scheduler, workers=workers, progress=progress)
    finally:
        if bar is not None:
            bar.render_finish()
    if plot:
        from .plot import plot_sweep

        plot_sweep(sp, rows, plot, protect=(spec, *sp.programs))
    if as_json:
        _echo_json(rows)
        return
    keys = [k for k, _ in sp.grid]
    click.echo("  ".join(["program", *keys, "eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "error"]))
    for r in rows:
        vals = [str(r.get(k, "")) for k in keys]
        nums = [f"{float(r[m]):.4g}" if r.get(m) not in (None, "") else "-" for m in METRICS[:3]]
        click.echo("  ".join([Path(r["program"]).name, *vals, *nums, r.get("error", "")]).rstrip())


from .cli_circle import circle_test as _circle_test  # noqa: E402  (the commands use the helpers above)
from .cli_ident import excite as _excite  # noqa: E402
from .cli_ident import identify as _identify  # noqa: E402
from .cli_linuxcnc import config_group as _config_group  # noqa: E402
from .cli_linuxcnc import linuxcnc as _linuxcnc  # noqa: E402

main.add_command(_excite)
main.add_command(_identify)
main.add_command(_circle_test)
main.add_command(_linuxcnc)
main.add_command(_config_group)

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

