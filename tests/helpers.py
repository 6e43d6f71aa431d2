"""Small builders shared by the tests: worlds from dicts and scripted controllers."""

from __future__ import annotations

from typing import Any

from nomad_pymunk import worldfile
from nomad_pymunk.control.base import Action, Observation


def world(obstacles: list[dict[str, Any]] | None = None, noise: bool = False,
          **sections: Any) -> worldfile.WorldSpec:
    """A world from start (0,0) to goal (5,0), ideal sensors unless ``noise``."""
    data: dict[str, Any] = {
        "name": "test",
        "robot": {"start": [0.0, 0.0], "goal": [5.0, 0.0]},
        "sonar": {"noise": noise},
        "odometry": {"noise": noise},
        "obstacle": obstacles or [],
    }
    for key, value in sections.items():
        data.setdefault(key, {}).update(value)
    return worldfile.from_dict(data)


def box(x0: float, y0: float, x1: float, y1: float) -> dict[str, Any]:
    return {"polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


def circle(x: float, y: float, r: float) -> dict[str, Any]:
    return {"circle": {"center": [x, y], "radius": r}}


class Scripted:
    """A controller that plays a fixed command (v m/s, omega rad/s) and records what it saw."""

    name = "scripted"

    def __init__(self, v: float, omega: float = 0.0):
        self.v, self.omega = v, omega
        self.seen: list[Observation] = []

    def act(self, obs: Observation) -> Action:
        self.seen.append(obs)
        return Action(self.v, self.omega)
