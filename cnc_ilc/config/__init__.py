"""Machine and run configuration: YAML in, frozen dataclasses out, validated once.

Units inside the dataclasses are mm, s and rad (feeds mm/s), except where a
field's name says otherwise: the ``ilc`` clamps and tolerances keep the µm of
their keys (``step_clamp_um``, ``reduce_tol_um``). The YAML names its units in
the key (``travel_mm``, ``vmax_deg_s``); rotary quantities are given in degrees
in the YAML and converted here.

The default configuration ``bc5.yaml`` (the machine of [L] §IV.A) is embedded
in the package, so that ``load_config(None)`` works without any file.

One module per section: :mod:`.machine` (``kinematics``, ``axes``, ``home``, ``tools``),
:mod:`.feed`, :mod:`.sim`, :mod:`.controller`, :mod:`.ilc`, :mod:`.identify`, :mod:`.trace`,
:mod:`.gcode`; :mod:`.model` the whole :class:`Config`; :mod:`.load` reading, overrides and
validation; :mod:`.schema` the validating reader every section uses.
"""

from .controller import ControllerCfg
from .feed import PLANNERS, WHOLE_PROGRAM_PLANNERS, FeedCfg
from .gcode import INTERPRETERS, GcodeCfg
from .identify import DynamicCfg, IdentCfg, RigidBodyCfg, RippleCfg, StaticCfg, ValidateCfg
from .ilc import IlcCfg
from .load import _yaml_value, apply_overrides, default_config_text, effective_config, load_config, parse_config
from .machine import LINEAR_AXES, Axis, Disturbance, Kinematics, LuGre, Ripple
from .model import Config
from .schema import yaml_load
from .sim import SimCfg, StepDisturbance
from .trace import TraceCfg

__all__ = [
    "INTERPRETERS", "LINEAR_AXES", "PLANNERS", "WHOLE_PROGRAM_PLANNERS", "Axis", "Config", "ControllerCfg",
    "Disturbance", "DynamicCfg", "FeedCfg", "GcodeCfg", "IdentCfg", "IlcCfg", "Kinematics", "LuGre",
    "RigidBodyCfg", "Ripple", "RippleCfg", "SimCfg", "StaticCfg", "StepDisturbance", "TraceCfg",
    "ValidateCfg", "_yaml_value", "apply_overrides", "default_config_text", "effective_config", "load_config",
    "parse_config",
    "yaml_load",
]
