"""``cncilc sweep``: a grid of programs × config overrides × a command, run as Dask tasks.

A spec (YAML)::

    config: configs/bc5.yaml          # optional (default: the embedded bc5.yaml)
    programs: [gcode_samples/saddle.nc]
    command: compensate               # run | compensate
    options: {iters: 3}               # compensate: iters, method, alpha, target_um
    set: [sim.noise.enabled=false]    # optional, applied to every cell
    grid:                             # config key paths; the cells are their product
      ilc.alpha: [0.3, 0.5, 0.7]
      ilc.q_filter_cutoff_mm: [0.25, 0.5, 1.0]

Paths are relative to the spec's directory. One row per cell: its key, the
program, the grid values, the config sha256, and the run's (or the last
iteration's) metrics, or the cell's one-line error. Each cell is a function
of its inputs alone, so the rows do not depend on where or in which order the
cells ran.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..config import yaml_load
from ..errors import CncIlcError, ConfigError

COMMANDS = ("run", "compensate")
_COMP_OPTS = {"iters": int, "method": str, "alpha": float, "target_um": float}
METRICS = ("eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad", "eps_p_mean_um", "eps_p_std_um",
           "saturated_samples", "cycle_time_s")


@dataclass(frozen=True)
class Cell:
    """One cell of a sweep: a program, the overrides of the config, the command and its options."""

    index: int
    program: str
    config: str | None
    overrides: tuple[str, ...]
    grid: tuple[tuple[str, object], ...]
    command: str
    options: tuple[tuple[str, object], ...]
    out_dir: str | None = None

    @property
    def key(self) -> str:
        """Stable identity of the cell (program and grid values): what a rerun skips by."""
        vals = ";".join(f"{k}={_text(v)}" for k, v in self.grid)
        return f"{Path(self.program).name}|{self.command}|{vals}"


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep specification."""

    path: str
    config: str | None
    programs: tuple[str, ...]
    command: str
    options: tuple[tuple[str, object], ...]
    fixed: tuple[str, ...]
    grid: tuple[tuple[str, tuple], ...]

    def cells(self, out_dir: str | None = None) -> list[Cell]:
        keys = [k for k, _ in self.grid]
        combos = list(itertools.product(*[v for _, v in self.grid])) if self.grid else [()]
        out = []
        for prog in self.programs:
            for vals in combos:
                i = len(out)
                grid = tuple(zip(keys, vals, strict=True))
                sets = self.fixed + tuple(f"{k}={_text(v)}" for k, v in grid)
                od = None if out_dir is None or self.command != "compensate" else str(Path(out_dir) / f"cell{i:04d}")
                out.append(Cell(i, prog, self.config, sets, grid, self.command, self.options, od))
        return out


def _text(v) -> str:
    return repr(v) if isinstance(v, float) else str(v)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec.

    Raises
    ------
    ConfigError
        Naming the key and what is allowed.
    """
    p = Path(path)
    try:
        data = yaml_load(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read sweep spec ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: is not valid YAML ({getattr(exc, 'problem', exc)})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: a sweep spec is a mapping with programs, command and grid")
    allowed = {"config", "programs", "command", "options", "set", "grid"}
    extra = sorted(set(data) - allowed)
    if extra:
        raise ConfigError(f"{p}: unknown key {extra[0]!r} (allowed: {', '.join(sorted(allowed))})")
    base = p.parent
    progs = data.get("programs")
    if not isinstance(progs, list) or not progs or not all(isinstance(x, str) for x in progs):
        raise ConfigError(f"{p}: programs: expected a non-empty list of G-code paths")
    progs = tuple(str((base / x).resolve()) if not Path(x).is_absolute() else x for x in progs)
    for x in progs:
        if not Path(x).is_file():
            raise ConfigError(f"{p}: programs: {x} does not exist")
    cfg = data.get("config")
    if cfg is not None:
        if not isinstance(cfg, str):
            raise ConfigError(f"{p}: config: expected a path")
        cfg = str((base / cfg).resolve()) if not Path(cfg).is_absolute() else cfg
    cmd = data.get("command", "run")
    if cmd not in COMMANDS:
        raise ConfigError(f"{p}: command: {cmd!r} is not one of {', '.join(COMMANDS)}")
    opts = data.get("options") or {}
    if not isinstance(opts, dict):
        raise ConfigError(f"{p}: options: expected a mapping")
    allowed_opts = _COMP_OPTS if cmd == "compensate" else {}
    for k, v in opts.items():
        if k not in allowed_opts:
            raise ConfigError(f"{p}: options.{k}: not an option of {cmd} "
                              f"(allowed: {', '.join(allowed_opts) or 'none'})")
        try:
            opts[k] = allowed_opts[k](v)
        except (TypeError, ValueError):
            raise ConfigError(f"{p}: options.{k}: expected {allowed_opts[k].__name__}, got {v!r}") from None
    fixed = data.get("set") or []
    if not isinstance(fixed, list) or not all(isinstance(x, str) and "=" in x for x in fixed):
        raise ConfigError(f"{p}: set: expected a list of KEY.PATH=VALUE")
    grid = data.get("grid") or {}
    if not isinstance(grid, dict):
        raise ConfigError(f"{p}: grid: expected a mapping of config key paths to lists of values")
    g = []
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ConfigError(f"{p}: grid.{k}: expected a non-empty list of values")
        g.append((str(k), tuple(v)))
    spec = SweepSpec(str(p), cfg, progs, cmd, tuple(sorted(opts.items())), tuple(fixed), tuple(g))
    # every cell's config must validate: refuse a bad grid before any task runs
    from ..config import load_config

    for cell in spec.cells()[:math.prod(len(v) for _, v in g) if g else 1]:   # one program's cells
        load_config(cell.config, cell.overrides)
    return spec


def run_cell(cell: Cell) -> dict:
    """Run one cell (in whatever process): its row; a user error becomes the row's ``error``."""
    from ..config import load_config

    row = {"cell": cell.key, "program": cell.program, "command": cell.command,
           **{k: _text(v) for k, v in cell.grid}}
    try:
        cfg = load_config(cell.config, cell.overrides)
        row["config_sha256"] = cfg.sha256
        if cell.command == "run":
            from ..gcode.programs import read
            from ..run.simulate import run_program

            prog = read(cell.program, cfg)
            m = run_program(prog, cfg).metrics
            row["iterations"] = 0
        else:
            import tempfile

            from ..ilc.compensate import compensate

            opts = dict(cell.options)
            with tempfile.TemporaryDirectory() as tmp:
                res = compensate(cell.program, cfg, out_dir=cell.out_dir or tmp, **opts)
            m = res.iterations[-1].metrics
            row["iterations"] = len(res.iterations) - 1
            row["best_iter"] = res.best_iter
        row.update({k: m[k] for k in METRICS if k in m})
        row["error"] = ""
    except CncIlcError as exc:
        row["error"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return row


def columns(spec: SweepSpec) -> list[str]:
    return ["cell", "program", "command", *[k for k, _ in spec.grid], "config_sha256", *METRICS,
            "iterations", "best_iter", "error"]


def read_results(path: str | Path) -> dict[str, dict]:
    """Rows of an earlier RESULTS.csv by cell key (empty if there is none)."""
    p = Path(path)
    if not p.exists():
        return {}
    with open(p, newline="", encoding="utf-8") as fh:
        return {r["cell"]: r for r in csv.DictReader(fh)}


def results_csv(spec: SweepSpec, rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns(spec), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell_text(r.get(k, "")) for k in columns(spec)})
    return buf.getvalue()


def _cell_text(v) -> str:
    if isinstance(v, float):
        return repr(v)
    return "" if v is None else str(v)


def run_sweep(spec: SweepSpec, output: str | Path | None = None, scheduler: str | None = None,
              workers: int | None = None, progress: Callable[[int, int], None] | None = None,
              client=None) -> list[dict]:
    """Run every cell not already done in ``output`` on Dask; rows in cell order.

    ``scheduler``: the address of a running Dask distributed scheduler; without it a
    ``LocalCluster`` of ``workers`` processes (default: all cores) is started and stopped.
    Cells with a row without error in ``output`` are skipped; failed ones are run again.
    ``output`` is rewritten atomically after every finished cell.
    """
    from ..io import write_atomic

    cells = spec.cells(None if output is None else str(Path(output).with_suffix("")) + ".cells")
    done = read_results(output) if output else {}
    rows: dict[int, dict] = {}
    todo = []
    for c in cells:
        prev = done.get(c.key)
        if prev is not None and not prev.get("error"):
            rows[c.index] = prev
        else:
            todo.append(c)

    def flush():
        if output:
            write_atomic(output, results_csv(spec, [rows[i] for i in sorted(rows)]),
                         protect=(spec.path, *spec.programs))
    if progress:
        progress(len(rows), len(cells))
    if todo:
        from dask.distributed import Client, LocalCluster, as_completed

        from ..run.parallel import default_jobs

        own = None
        if client is None:
            if scheduler:
                client = own = Client(scheduler)
            else:
                cluster = LocalCluster(n_workers=workers or default_jobs(), threads_per_worker=1,
                                       processes=True, dashboard_address=":0")
                client = own = Client(cluster)
        try:
            futs = {client.submit(run_cell, c, pure=False): c for c in todo}
            for fut in as_completed(futs):
                c = futs[fut]
                try:
                    rows[c.index] = fut.result()
                except Exception as exc:       # a worker lost or a bug in one cell: recorded, not fatal
                    msg = str(exc).splitlines()[0] if str(exc) else ""
                    rows[c.index] = {"cell": c.key, "program": c.program, "command": c.command,
                                     **{k: _text(v) for k, v in c.grid}, "error": f"{type(exc).__name__}: {msg}"}
                flush()
                if progress:
                    progress(len(rows), len(cells))
        finally:
            if own is not None:
                cl = own.cluster if hasattr(own, "cluster") else None
                own.close()
                if cl is not None and not scheduler:
                    cl.close()
    flush()
    return [rows[i] for i in sorted(rows)]
