#!/usr/bin/python3
"""cncilc's headless LinuxCNC display: run one program, log it with halsampler, shut down.

LinuxCNC starts the INI's ``[DISPLAY] DISPLAY`` once HAL runs, as ``DISPLAY -ini INI``, and shuts
everything down when it exits. This runs on Debian's /usr/bin/python3, where the ``linuxcnc``
module lives (not cncilc's venv); ``cncilc linuxcnc run`` sets the environment:

- CNCILC_PROGRAM: the program to run;
- CNCILC_RAW: where halsampler's rows go;
- CNCILC_STATUS: where the outcome goes, as JSON ({"ok", "error", "seconds", "messages"});
- CNCILC_TIMEOUT_S: the longest the program may run.

Steps: estop reset, machine on, home every joint, auto mode, open, run, wait until the
interpreter is idle and the motion queue empty; LinuxCNC's first error aborts the run.
"""

import json
import os
import subprocess
import sys
import time

import linuxcnc

ERRORS = (linuxcnc.NML_ERROR, linuxcnc.OPERATOR_ERROR)
POLL_S = 0.005


def main():
    status = {"ok": False, "error": None, "seconds": 0.0, "messages": []}
    out = os.environ["CNCILC_STATUS"]
    with open(os.environ["CNCILC_RAW"], "w") as raw:
        sampler = subprocess.Popen(["halsampler", "-t"], stdout=raw)
        try:
            run(status, os.environ["CNCILC_PROGRAM"], float(os.environ.get("CNCILC_TIMEOUT_S", "3600")))
        except Exception as exc:       # the display must always write its status and exit
            status["error"] = status["error"] or f"{type(exc).__name__}: {exc}"
        finally:
            time.sleep(0.05)           # the last rows through the FIFO
            sampler.terminate()
            sampler.wait()
    with open(out + ".tmp", "w") as fh:
        json.dump(status, fh)
    os.replace(out + ".tmp", out)
    c = linuxcnc.command()
    c.state(linuxcnc.STATE_OFF)
    c.state(linuxcnc.STATE_ESTOP)


def run(status, program, timeout_s):
    s, c, e = linuxcnc.stat(), linuxcnc.command(), linuxcnc.error_channel()

    def check():
        msg = e.poll()
        while msg:
            kind, text = msg
            if kind in ERRORS:
                status["error"] = status["error"] or text.strip()
            else:
                status["messages"].append(text.strip())
            msg = e.poll()
        return status["error"] is None

    def until(pred, limit, what):
        t = time.time()
        while time.time() - t < limit:
            s.poll()
            if not check():
                return False
            if pred():
                return True
            time.sleep(POLL_S)
        status["error"] = f"timed out after {limit:g} s {what}"
        return False

    for cmd in ((c.state, linuxcnc.STATE_ESTOP_RESET), (c.state, linuxcnc.STATE_ON),
                (c.mode, linuxcnc.MODE_MANUAL), (c.teleop_enable, 0), (c.home, -1)):
        cmd[0](cmd[1])
        c.wait_complete()
    if not until(lambda: all(s.homed[j] for j in range(s.joints)), 10.0, "homing"):
        return
    c.mode(linuxcnc.MODE_AUTO)
    c.wait_complete()
    c.program_open(program)
    c.wait_complete()
    if not check():
        return
    t0 = time.time()
    c.auto(linuxcnc.AUTO_RUN, 0)
    if not until(lambda: s.interp_state != linuxcnc.INTERP_IDLE or s.queue > 0, 5.0, "starting the program"):
        return
    done = until(lambda: s.interp_state == linuxcnc.INTERP_IDLE and s.queue == 0 and not s.paused,
                 timeout_s, "running the program")
    status["seconds"] = time.time() - t0
    if not done:
        c.abort()
        return
    time.sleep(0.1)                # the axes settle; motion reports errors a cycle late
    if check():
        status["ok"] = True


if __name__ == "__main__":
    main()
    sys.exit(0)
