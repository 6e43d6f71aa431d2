"""Writing a WorldSpec back as TOML text (canonical form)."""

from __future__ import annotations

from typing import Any

from .schema import WorldSpec

_SECTIONS = ("robot", "controller", "sonar", "odometry", "sim", "bounds", "map", "localization")


def to_toml(spec: WorldSpec) -> str:
    """Write a WorldSpec back as TOML (what differs from the defaults, what the world set
    even at its default value, plus the required keys), so that ``load(to_toml(s)) == s``
    and a section's key the world set stays set: the navigator keeps its leg departures
    (``oa_tangent``, ...) only for the ``[controller]`` keys a world leaves out, so a world
    setting ``oa_tangent = 0.0`` (the paper's eq. (3), the default) must keep that line."""
    data = spec.model_dump(exclude_defaults=True, mode="json")
    given = spec.model_dump(exclude_unset=True, mode="json")
    for section in _SECTIONS:
        if not isinstance(given.get(section), dict):
            continue
        extra = {k: v for k, v in given[section].items()
                 if k not in data.get(section, {}) and v is not None and not isinstance(v, dict)}
        if extra:
            order = list(type(getattr(spec, section)).model_fields)
            both = {**data.get(section, {}), **extra}
            data[section] = {k: both[k] for k in order if k in both}
    data.setdefault("robot", {})
    data["robot"]["start"] = list(spec.robot.start)
    data["robot"]["goal"] = list(spec.robot.goal)
    lines = [f"name = {toml_value(spec.name)}"]
    if spec.description:
        lines.append(f"description = {toml_value(spec.description)}")
    for section in _SECTIONS:
        if section in data and data[section]:
            lines.append(f"\n[{section}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in data[section].items()]
    own = data.get("obstacle", [])
    own = own[: len(own) - spec.map_obstacle_count] if spec.map_obstacle_count else own
    for ob in own:
        lines.append("\n[[obstacle]]")
        lines += [f"{k} = {toml_value(v)}" for k, v in ob.items() if v is not None]
    return "\n".join(lines) + "\n"


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b",
            "\f": "\\f", "\x7f": "\\u007F"}
_ESCAPES.update({chr(c): f"\\u{c:04X}" for c in range(0x20) if chr(c) not in _ESCAPES})


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + "".join(_ESCAPES.get(c, c) for c in v) + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")
