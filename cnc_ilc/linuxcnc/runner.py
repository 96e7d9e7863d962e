"""Run a program on LinuxCNC headless and write its log (``cncilc linuxcnc run``).

LinuxCNC 2.9 runs as root when ``RTAPI_UID`` names another uid and its FIFO lives where that uid
can write; the machine's display is cncilc's (:mod:`cnc_ilc.linuxcnc.display`), which runs the
program and logs it with halsampler. The log is written as a CSV with the header cncilc's
``trace`` defaults read: ``t_s`` (sample number × servo period), ``program_line``, each joint's
command ``<AXIS>_ref_mm`` / ``_deg`` (``motor-pos-cmd``) and feedback ``<AXIS>_act_*``
(``motor-pos-fb``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io import atomic_output
from .ini import read_ini
from .machine import LinuxcncError, drive_module

#: the uid LinuxCNC's rtapi_app runs as when cncilc runs as root (nobody)
RTAPI_UID = "65534"
#: rows kept before the program's first line and after its last (s of servo periods): the axes
#: at rest before, and settling after
KEEP_BEFORE_S = 0.2
KEEP_AFTER_S = 1.0
#: seconds LinuxCNC may take beyond a timeout to shut down once its display is told to stop
SHUTDOWN_S = 20.0


@dataclass(frozen=True)
class LinuxcncRun:
    """A finished run: the log written, the program's own time (s, from AUTO_RUN to idle), the
    whole wall time (s, start-up and shut-down included) and the rows logged."""

    log: Path
    program_s: float
    wall_s: float
    rows: int


def linuxcnc_available() -> str | None:
    """Why LinuxCNC cannot be run here (a one-line reason), or None."""
    for exe in ("linuxcnc", "halsampler", "halcmd"):
        if shutil.which(exe) is None:
            return f"LinuxCNC is not installed ({exe} not found; apt-get install linuxcnc-uspace)"
    if not Path("/usr/bin/python3").exists():
        return "/usr/bin/python3 (the python LinuxCNC's modules are built for) is missing"
    return None


def _pgrep(name: str) -> str | None:
    r = subprocess.run(["pgrep", "-x", name], capture_output=True, text=True)
    return r.stdout.split()[0] if r.returncode == 0 and r.stdout.strip() else None


def running_linuxcnc() -> str | None:
    """The process of a LinuxCNC already running here, or None (one LinuxCNC per machine)."""
    for name in ("linuxcnc", "milltask", "rtapi_app"):
        pid = _pgrep(name)
        if pid:
            return f"{name} (pid {pid})"
    return None


#: how long a LinuxCNC that has shut down may take to let its rtapi_app go (s); measured 1.7 to
#: 1.8 s after the linuxcnc script returns
LINGER_S = 10.0


def _wait_for_shutdown() -> None:
    """Wait while the milltask and rtapi_app of a LinuxCNC that has shut down (its linuxcnc script
    gone) exit: the previous run's, which outlive the script by about 1.7 s. They are waited for
    here, at the next start, so that a run does not pay for them and learning overlaps them."""
    t = time.perf_counter()
    while ((_pgrep("rtapi_app") or _pgrep("milltask")) and not _pgrep("linuxcnc")
           and time.perf_counter() - t < LINGER_S):
        time.sleep(0.05)


def _columns(ini: dict) -> tuple[list[str], list[bool], float]:
    """The log's axis names, which are rotary, and the servo period (s), from the INI."""
    coords = ini.get("TRAJ", {}).get("COORDINATES", "").replace(" ", "").upper()
    njoints = int(ini.get("KINS", {}).get("JOINTS", len(coords) or 0))
    if not coords or njoints != len(coords):
        raise LinuxcncError(f"[TRAJ] COORDINATES {coords!r} and [KINS] JOINTS {njoints}: cncilc logs one joint "
                            f"per coordinate")
    try:
        period = int(ini["EMCMOT"]["SERVO_PERIOD"]) * 1e-9
    except (KeyError, ValueError):
        raise LinuxcncError("[EMCMOT] SERVO_PERIOD is missing or not an integer (ns)") from None
    return list(coords), [a in "ABC" for a in coords], period


def refuse_spindle_sync(program: str | Path, axes: tuple[str, ...]) -> None:
    """Refuse a program with spindle-synchronised motion (G33, G33.1, G76, G95) for a machine cncilc
    wrote: it has no spindle, and LinuxCNC would wait for the spindle's index or speed until the
    timeout. The program is read through LinuxCNC's interpreter (its subroutines too); a program it
    does not read is left to LinuxCNC.

    Raises
    ------
    SpindleSyncError
        ``FILE:LINE:`` and what waits.
    """
    from ..errors import GcodeError, SpindleSyncError
    from ..machine.limits import check_runnable
    from .interp import interpreter_missing, read_program_linuxcnc

    if interpreter_missing() is not None:
        return
    try:
        check_runnable(read_program_linuxcnc(program, axes, compact=True))
    except SpindleSyncError as exc:                  # G33.1, G76, G95 at the read; G33 after it
        raise SpindleSyncError(exc.path, exc.line_no, f"{exc.code} is spindle-synchronised motion: the machine "
                                                      "cncilc wrote has no spindle, so LinuxCNC would wait for it "
                                                      "until the timeout", exc.code) from None
    except GcodeError:
        return


def run_program(program: str | Path, ini_path: str | Path, log_path: str | Path, timeout_s: float = 600.0,
                protect: tuple = ()) -> LinuxcncRun:
    """Run ``program`` on the LinuxCNC machine ``ini_path`` (written by ``cncilc linuxcnc config``)
    and write its log to ``log_path`` atomically.

    Raises
    ------
    LinuxcncError
        LinuxCNC missing or already running, an INI it refuses or whose display is not cncilc's,
        LinuxCNC's own error (soft limits, the interpreter), a timeout. Nothing is written then,
        and no LinuxCNC process is left behind.
    """
    why = linuxcnc_available()
    if why:
        raise LinuxcncError(why)
    ini_path = Path(ini_path).resolve()
    ini = read_ini(ini_path)
    display = ini.get("DISPLAY", {}).get("DISPLAY", "")
    if not display.endswith("cncilc-display.py"):
        raise LinuxcncError(f"{ini_path}: its [DISPLAY] DISPLAY is {display!r}, not cncilc's headless display "
                            f"(write the machine with cncilc linuxcnc config, or add its sampler with --hal-only)")
    axes, rotary, period = _columns(ini)
    hal = [ini_path.parent / h for h in ini.get("HAL", {}).get("HALFILE_ALL", [])]
    if any(h.exists() and "cncilc_drive" in h.read_text(encoding="utf-8") for h in hal):
        drive_module()
        refuse_spindle_sync(program, tuple(axes))
    _wait_for_shutdown()
    other = running_linuxcnc()
    if other:
        raise LinuxcncError(f"a LinuxCNC is already running here ({other}); one LinuxCNC runs per machine")
    program = Path(program).resolve()
    with tempfile.TemporaryDirectory(prefix="cncilc-lcnc-") as d:
        d = Path(d)
        fifo = d / "fifo"
        fifo.mkdir()
        fifo.chmod(0o1777)
        d.chmod(0o755)
        raw, status = d / "raw.txt", d / "status.json"
        env = {**os.environ, "CNCILC_PROGRAM": str(program), "CNCILC_RAW": str(raw), "CNCILC_STATUS": str(status),
               "CNCILC_TIMEOUT_S": f"{timeout_s:g}", "RTAPI_FIFO_PATH": str(fifo / "rtapi_fifo")}
        if os.geteuid() == 0:
            env["RTAPI_UID"] = RTAPI_UID
        env.pop("DISPLAY", None)       # no X: LinuxCNC's script then prints instead of popping windows
        env["HOME"] = str(d)           # where LinuxCNC copies its debug output when it fails
        t0 = time.perf_counter()
        _launch(ini_path, env, d / "linuxcnc.out", timeout_s + SHUTDOWN_S + 30.0)
        wall = time.perf_counter() - t0
        st = _status(status, d / "linuxcnc.out", ini_path)
        rows = _write_log(raw, log_path, axes, rotary, period, protect)
    return LinuxcncRun(Path(log_path), float(st["seconds"]), wall, rows)


def _launch(ini_path: Path, env: dict, out: Path, limit_s: float) -> None:
    """Run ``linuxcnc INI`` to its end (its display exits when the program is done); on a timeout
    its process group is killed and HAL unloaded, so that nothing is left behind."""
    with open(out, "w") as fh:
        p = subprocess.Popen(["linuxcnc", str(ini_path)], cwd=ini_path.parent, env=env, stdout=fh,
                             stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            p.wait(timeout=limit_s)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            subprocess.run(["halrun", "-U"], env=env, capture_output=True, timeout=30)
            raise LinuxcncError(f"LinuxCNC did not finish within {limit_s:g} s (stopped; nothing written)") from None


def _status(path: Path, out: Path, ini_path: Path) -> dict:
    """The display's outcome; LinuxCNC's first error as one line."""
    if not path.exists():
        text = "\n".join(f.read_text(errors="replace") for f in (out, out.parent / "linuxcnc_debug.txt",
                                                                 out.parent / "linuxcnc_print.txt") if f.exists())
        tail = [ln.strip() for ln in text.splitlines() if ln.strip() and "fallback_uid" not in ln]
        hint = next((ln for ln in tail if re.search(r"rror|not found|[Ff]ail|can't|cannot|[Uu]nknown", ln)),
                    tail[-1] if tail else "no output")
        raise LinuxcncError(f"{ini_path}: LinuxCNC did not start the program: {hint}")
    st = json.loads(path.read_text())
    if not st.get("ok"):
        raise LinuxcncError(f"LinuxCNC: {st.get('error') or 'the program did not finish'}")
    return st


def _read_raw(raw: Path, n_axes: int) -> np.ndarray:
    """halsampler's rows (sample number, line, commands, feedbacks); an overrun is refused."""
    text = raw.read_text()
    if "overrun" in text:
        raise LinuxcncError("halsampler fell behind the servo thread (overrun): samples were lost; nothing written")
    data = np.loadtxt(raw, ndmin=2) if text.strip() else np.zeros((0, 2 + 2 * n_axes))
    if data.shape[1] != 2 + 2 * n_axes:
        raise LinuxcncError(f"halsampler wrote {data.shape[1]} columns, not {2 + 2 * n_axes}: the machine's "
                            f"sampler is not cncilc's")
    if len(data) and np.any(np.diff(data[:, 0]) != 1):
        raise LinuxcncError("halsampler's sample numbers skip: samples were lost; nothing written")
    return data


def _write_log(raw: Path, log_path, axes, rotary, period: float, protect) -> int:
    """The CSV log from halsampler's rows, the idle time before and after the program trimmed."""
    data = _read_raw(raw, len(axes))
    busy = np.nonzero(data[:, 1] > 0)[0]
    if not len(busy):
        raise LinuxcncError("LinuxCNC ran no line of the program (the log shows none)")
    lo = max(int(busy[0] - KEEP_BEFORE_S / period), 0)
    hi = min(int(busy[-1] + KEEP_AFTER_S / period) + 1, len(data))
    data = data[lo:hi]
    unit = ["deg" if r else "mm" for r in rotary]
    cols = ["t_s", "program_line", *[f"{a}_ref_{u}" for a, u in zip(axes, unit, strict=True)],
            *[f"{a}_act_{u}" for a, u in zip(axes, unit, strict=True)]]
    t = (data[:, 0] - data[0, 0]) * period
    body = np.column_stack([t, data[:, 1:]])
    with atomic_output(log_path, protect) as tmp:
        np.savetxt(tmp, body, delimiter=",", header=",".join(cols), comments="",
                   fmt=["%.6f", "%d"] + ["%.6f"] * (2 * len(axes)))
    return len(body)
