"""LinuxCNC INI files: reading them, and a cncilc config from one (``cncilc config from-ini``).

Written here rather than with :mod:`configparser`: LinuxCNC's INI repeats keys (``HALFILE``,
``HALCMD``, ``REMAP``), which configparser refuses, and its comments start with ``#`` or ``;``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import yaml

from ..errors import ConfigError
from .machine import LinuxcncError

#: LinuxCNC's kinematics modules cncilc has a chain for, and its type for each
KINEMATICS = {"trivkins": "xyz", "xyzbc-trt-kins": "bc_trt", "xyzac-trt-kins": "ac_trt"}
#: what a jerk limit is, for a planner that has none (LinuxCNC 2.9 plans trapezoids): the time
#: (s) to reach the axis's acceleration, so jmax = amax / JERK_RAMP_S
JERK_RAMP_S = 0.01


def read_ini(path: str | Path) -> dict:
    """The INI's sections {name: {KEY: value}} (the last of a repeated key), with every value of a
    repeated key under ``KEY_ALL`` (a list, in order).

    Raises
    ------
    LinuxcncError
        An unreadable file, or a line that is neither a section, a key = value, nor a comment.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise LinuxcncError(f"{p}: cannot read INI ({exc.strerror})") from None
    out: dict = {}
    sec = None
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        m = re.fullmatch(r"\[([^\]]+)\]", line)
        if m:
            sec = out.setdefault(m.group(1).strip(), {})
            continue
        if "=" not in line or sec is None:
            raise LinuxcncError(f"{p}:{no}: not an INI line (a [SECTION] or KEY = value): {line[:60]}")
        key, val = (s.strip() for s in line.split("=", 1))
        sec[key] = val
        sec.setdefault(key + "_ALL", []).append(val)
    return out


def _num(ini: dict, sec: str, key: str, path, default=None) -> float:
    raw = ini.get(sec, {}).get(key)
    if raw is None:
        if default is None:
            raise LinuxcncError(f"{path}: [{sec}] {key} is missing")
        return default
    try:
        return float(raw)
    except ValueError:
        raise LinuxcncError(f"{path}: [{sec}] {key} = {raw!r} is not a number") from None


def _hal_lines(ini: dict, base: Path) -> list[str]:
    """Every HAL command the machine runs: its HALFILEs (those that exist) and HALCMDs."""
    lines = []
    for f in ini.get("HAL", {}).get("HALFILE_ALL", []):
        p = base / f
        if p.suffix == ".hal" and p.exists():
            lines += p.read_text(encoding="utf-8", errors="replace").splitlines()
    lines += ini.get("HAL", {}).get("HALCMD_ALL", [])
    return [ln.split("#")[0].strip() for ln in lines]


def kins_params(ini: dict, base: Path, kins: str) -> dict[str, float]:
    """The kinematics' parameters set in HAL: ``setp <kins>.<pin> V``, or ``sets SIG V`` on a
    signal netted to such a pin (as LinuxCNC's trt sample configs do)."""
    lines = _hal_lines(ini, base)
    pins: dict[str, float] = {}
    nets: dict[str, str] = {}
    for ln in lines:
        w = ln.split()
        if len(w) >= 3 and w[0] == "net":
            for pin in w[2:]:
                if pin.startswith(kins + "."):
                    nets[w[1]] = pin[len(kins) + 1:]
    for ln in lines:
        w = ln.split()
        if len(w) == 3 and w[0] == "setp" and w[1].startswith(kins + "."):
            pins[w[1][len(kins) + 1:]] = float(w[2])
        elif len(w) == 3 and w[0] == "sets" and w[1] in nets:
            pins[nets[w[1]]] = float(w[2])
    return pins


def config_from_ini(path: str | Path) -> str:
    """A cncilc config (YAML text) for the LinuxCNC machine of INI ``path``: its kinematics by name
    and parameters, its axes' travel, velocity and acceleration (joint limits where tighter), its
    servo period. The servo model (gains, masses) is cncilc's default machine's where the INI's
    joints give no ``P`` / ``FF1``, to be identified from the machine's logs (``cncilc identify``).

    Raises
    ------
    LinuxcncError
        A kinematics cncilc has no chain for, missing limits, a malformed INI.
    """
    from ..config import default_config_text

    p = Path(path)
    ini = read_ini(p)
    kin_raw = ini.get("KINS", {}).get("KINEMATICS", "").split()
    if not kin_raw:
        raise LinuxcncError(f"{p}: [KINS] KINEMATICS is missing")
    name = kin_raw[0]
    if name not in KINEMATICS:
        raise LinuxcncError(f"{p}: [KINS] KINEMATICS {name}: cncilc has chains for "
                            f"{', '.join(sorted(KINEMATICS))}")
    typ = KINEMATICS[name]
    coords = ini.get("TRAJ", {}).get("COORDINATES", "").replace(" ", "").upper()
    want = "XYZ" if typ == "xyz" else ("XYZBC" if typ == "bc_trt" else "XYZAC")
    if coords != want:
        raise LinuxcncError(f"{p}: [TRAJ] COORDINATES {coords!r}: {name} in cncilc moves {want}")
    base = yaml.safe_load(default_config_text())
    kin: dict = {"type": typ}
    if typ != "xyz":
        par = kins_params(ini, p.parent, name)
        for k in ("x-rot-point", "y-rot-point", "z-rot-point", "x-offset" if typ == "bc_trt" else "y-offset",
                  "z-offset"):
            kin[k.replace("-", "_")] = par.get(k, 0.0)
        kin["conventional_directions"] = int(par.get("conventional-directions", 0))
    servo_s = _num(ini, "EMCMOT", "SERVO_PERIOD", p) * 1e-9
    axes = {}
    default_axes = base["axes"]
    for j, a in enumerate(coords):
        rot = a in "ABC"
        sec, jsec = f"AXIS_{a}", f"JOINT_{j}"
        lo = max(_num(ini, sec, "MIN_LIMIT", p), _num(ini, jsec, "MIN_LIMIT", p, -math.inf))
        hi = min(_num(ini, sec, "MAX_LIMIT", p), _num(ini, jsec, "MAX_LIMIT", p, math.inf))
        v = min(_num(ini, sec, "MAX_VELOCITY", p), _num(ini, jsec, "MAX_VELOCITY", p, math.inf))
        acc = min(_num(ini, sec, "MAX_ACCELERATION", p), _num(ini, jsec, "MAX_ACCELERATION", p, math.inf))
        ref = dict(default_axes.get(a) or default_axes["B" if a == "A" else "X"])
        u = "deg" if rot else "mm"
        ax = {f"travel_{u}": [lo, hi], f"vmax_{u}_s": v, f"amax_{u}_s2": acc,
              f"jmax_{u}_s3": acc / JERK_RAMP_S}
        for k in ("kv_1_s", "kff", "vel_kp", "vel_ti_s", "inertia", "viscous", "force_max"):
            ax[k] = ref[k]
        if "P" in ini.get(jsec, {}):
            ax["kv_1_s"] = _num(ini, jsec, "P", p)
        if "FF1" in ini.get(jsec, {}):
            ax["kff"] = _num(ini, jsec, "FF1", p)
        enc = "encoder_counts_rev" if rot else "encoder_res_mm"
        ax[enc] = ref.get(enc, 2949120 if rot else 0.0001)
        axes[a] = ax
    machine = ini.get("EMC", {}).get("MACHINE", p.stem)
    cfg = {"name": f"{p.stem} (from LinuxCNC's {machine})", "kinematics": kin,
           "coords": "axis", "decimals": 4,
           "feed": {"servo_period_s": servo_s, "rapid_feed_mm_min": base["feed"]["rapid_feed_mm_min"]},
           "axes": axes, "sim": {"substep_s": servo_s / max(round(servo_s / 1e-4), 1)}}
    head = (f"# written by cncilc config from-ini from {p}\n"
            f"# kinematics {name}, limits and servo period from the INI; LinuxCNC 2.9 plans without a jerk\n"
            f"# limit: jmax = amax / {JERK_RAMP_S:g} s. The servo model (kv, kff unless the joints give P and\n"
            f"# FF1; vel_kp, vel_ti, inertia, viscous, force_max) is cncilc's default machine's: identify\n"
            f"# yours from logs (cncilc identify).\n")
    text = head + yaml.safe_dump(cfg, sort_keys=False, default_flow_style=None, width=100)
    from ..config import parse_config

    try:
        parse_config(text, str(p))
    except ConfigError as exc:
        raise LinuxcncError(f"{p}: the config written from it does not validate: {exc}") from None
    return text
