"""Write the identified config: the input YAML, comments and layout kept, with the identified values in.

ruamel.yaml's round trip keeps the user's comments, key order and flow
style; PyYAML would drop every comment of a file the user annotated.
"""

from __future__ import annotations

import io

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq

from ..config import default_config_text, parse_config
from ..errors import ConfigError
from .base import IdentResult, flatten

#: significant digits written (well below every standard error seen)
DIGITS = 6


def _yaml() -> YAML:
    y = YAML()
    y.preserve_quotes = True
    y.width = 4096
    return y


def _num(v: float):
    return float(f"{float(v):.{DIGITS}g}")


def _set(node: CommentedMap, path: list[str], value, note: str | None) -> None:
    for part in path[:-1]:
        nxt = node.get(part)
        if nxt is None:
            nxt = CommentedMap()
            node[part] = nxt
        node = nxt
    key = path[-1]
    if key == "harmonics":
        seq = CommentedSeq()
        for row in value:
            r = CommentedSeq([int(row[0]), *(_num(x) for x in row[1:])])
            r.fa.set_flow_style()
            seq.append(r)
        value = seq
    elif isinstance(value, float):
        value = _num(value)
    node[key] = value
    if note and not node.fa.flow_style():
        node.yaml_add_eol_comment(note, key)


def _overrides(root: CommentedMap, overrides) -> None:
    from ..config import _yaml_value

    for item in overrides:
        key, _, value = item.partition("=")
        _set(root, key.strip().split("."), _yaml_value(value), None)


def identified_config_text(source_text: str, overrides, result: IdentResult) -> str:
    """The YAML text of the input config (with its --set overrides) and the identified values.

    Raises
    ------
    ConfigError
        If the result does not make a valid config (it is checked by parsing it).
    """
    y = _yaml()
    root = y.load(source_text)
    _overrides(root, overrides)
    base = ["axes", result.axis]
    for key, value in flatten(result.params):
        _set(root, base + key.split("."), value, f"identified: {result.procedure}")
    buf = io.StringIO()
    y.dump(root, buf)
    fit = result.fit
    head = [f"# identified by cncilc identify {result.procedure} --axis {result.axis}",
            f"#   from config sha256 {result.config_sha256}",
            *(f"#   log {p} sha256 {h}" for p, h in result.logs),
            f"#   fit: rms_residual {fit['rms_residual']:.4g} {fit.get('residual_unit', '')}, "
            f"r2 {fit['r2']:.6f}, {fit['n_samples']} samples",
            *(f"#   {k} = {_fmt(v)}" for k, v in flatten(result.params))]
    text = "\n".join(head) + "\n" + buf.getvalue()
    try:
        parse_config(text, "<identified config>")
    except ConfigError as exc:
        raise ConfigError(f"the identified values do not make a valid config: {exc}") from None
    return text


def _fmt(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return f"{v:.{DIGITS}g}" if isinstance(v, float) else str(v)


def source_text(path) -> str:
    """The text of the config file at path, or of the embedded default for None."""
    if path is None:
        return default_config_text()
    with open(path, encoding="utf-8") as fh:
        return fh.read()
