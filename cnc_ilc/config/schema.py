"""The YAML reader and the validating reader of one section (:class:`Section`): every key is
read once, with its range, and what is left over is reported as unknown."""

from __future__ import annotations

import math
import re
from typing import Any

import yaml

from ..errors import ConfigError


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e5`` and ``2E-3`` are numbers (YAML 1.1,
    which PyYAML follows, wants ``1.0e+5`` and reads ``1e5`` as a string)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                   |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                   |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                   |[-+]?\.(?:inf|Inf|INF)
                   |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def yaml_load(text: str):
    """``yaml.safe_load`` with YAML 1.2 floats (see :class:`_Loader`)."""
    return yaml.load(text, Loader=_Loader)


class Section:
    """A dict being consumed key by key, so that leftovers can be reported as unknown.

    ``record``: a dict that receives every key as it is read, with the value it takes (the
    given one, or the default), in the YAML's units, sub-sections as nested dicts: the effective
    config (``cncilc config show``). The accessors return what they record.

    ``spec``: a dict that receives every key's description as it is read, by its full path: its
    kind, allowed range or choices, default and ``doc`` (what it means, in what unit) — the
    configuration reference is generated from it (:mod:`.reference`), so each key's meaning,
    unit, range and default have one source, the line that validates it.
    """

    def __init__(self, data: Any, path: str, record: dict | None = None, spec: dict | None = None):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(data).__name__} {data!r}")
        self.data = dict(data)
        self.path = path
        self.allowed: list[str] = []
        self.record = record
        self.spec = spec

    def _note(self, key: str, kind: str, default, doc: str) -> None:
        if self.spec is not None:
            self.spec.setdefault(self._key(key), {"kind": kind, "default": default, "doc": doc})

    def _keep(self, key: str, value):
        if self.record is not None:
            self.record[key] = list(value) if isinstance(value, tuple) else value
        return value

    def _key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def num(self, key, default=None, lo=-math.inf, hi=math.inf, integer=False, lo_open=False, doc=""):
        self.allowed.append(key)
        self._note(key, f"{'integer' if integer else 'number'} in {rng_text(lo, hi, lo_open)}", default, doc)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (required number in {rng_text(lo, hi, lo_open)})")
            return self._keep(key, default)
        v = self.data.pop(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{self._key(key)}: expected a number in {rng_text(lo, hi, lo_open)}, got {v!r}")
        if integer and int(v) != v:
            raise ConfigError(f"{self._key(key)}: expected an integer in {rng_text(lo, hi, lo_open)}, got {v!r}")
        if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
            raise ConfigError(f"{self._key(key)}: {v!r} is out of range; allowed {rng_text(lo, hi, lo_open)}")
        return self._keep(key, int(v) if integer else float(v))

    def choice(self, key, choices, default=None, doc=""):
        self.allowed.append(key)
        self._note(key, "one of " + " | ".join(map(str, choices)), default, doc)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (one of {', '.join(choices)})")
            return self._keep(key, default)
        v = self.data.pop(key)
        if v not in choices:
            raise ConfigError(f"{self._key(key)}: {v!r} is not allowed; one of {', '.join(map(str, choices))}")
        return self._keep(key, v)

    def text(self, key, default=None, doc=""):
        self.allowed.append(key)
        self._note(key, "string", default, doc)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (a string)")
            return self._keep(key, default)
        v = self.data.pop(key)
        if not isinstance(v, str):
            raise ConfigError(f"{self._key(key)}: expected a string, got {v!r}")
        return self._keep(key, v)

    def flag(self, key, default, doc=""):
        self.allowed.append(key)
        self._note(key, "true | false", default, doc)
        if key not in self.data:
            return self._keep(key, default)
        v = self.data.pop(key)
        if not isinstance(v, bool):
            raise ConfigError(f"{self._key(key)}: expected true or false, got {v!r}")
        return self._keep(key, v)

    def vec(self, key, n, default=None, lo=-math.inf, hi=math.inf, doc=""):
        self.allowed.append(key)
        self._note(key, f"list of {n} numbers in {rng_text(lo, hi)}", None if default is None else list(default), doc)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (a list of {n} numbers)")
            return self._keep(key, tuple(default))
        v = self.data.pop(key)
        if (not isinstance(v, (list, tuple)) or len(v) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            raise ConfigError(f"{self._key(key)}: expected a list of {n} numbers, got {v!r}")
        for x in v:
            if not math.isfinite(x) or x < lo or x > hi:
                raise ConfigError(f"{self._key(key)}: {x!r} is out of range; allowed {rng_text(lo, hi)}")
        return self._keep(key, tuple(float(x) for x in v))

    def sub(self, key, doc="") -> Section:
        self.allowed.append(key)
        self._note(key, "section", None, doc)
        rec = None
        if self.record is not None:
            rec = self.record.setdefault(key, {})
        return Section(self.data.pop(key, None), self._key(key), rec, self.spec)

    def raw(self, key, default=None, kind="list", doc=""):
        self.allowed.append(key)
        self._note(key, kind, default, doc)
        return self._keep(key, self.data.pop(key, default))

    def done(self):
        if self.data:
            k = sorted(self.data)[0]
            raise ConfigError(
                f"{self._key(k)}: unknown key; allowed keys here: {', '.join(self.allowed) or '(none)'}"
            )


def rng_text(lo, hi, lo_open=False):
    left = "(" if lo_open else "["
    return f"{left}{lo:g}, {hi:g}]"
