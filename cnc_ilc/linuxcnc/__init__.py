"""LinuxCNC in the loop: a LinuxCNC machine for a cncilc config, a headless run that logs it,
and a cncilc config from a LinuxCNC INI.

- :mod:`.machine`: ``write_machine`` (INI, HAL, the ``cncilc_drive`` component, the sampler);
- :mod:`.runner`: ``run_program`` (start, estop reset, on, home, run, wait, log, shut down);
- :mod:`.ini`: ``read_ini`` and ``config_from_ini``;
- :mod:`.display`: the headless display LinuxCNC runs (on Debian's /usr/bin/python3).

LinuxCNC itself runs in its own processes; cncilc's venv never imports its Python modules.
"""

from .machine import LinuxcncError, write_machine

__all__ = ["LinuxcncError", "write_machine"]
