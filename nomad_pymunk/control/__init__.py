"""Pure control: the paper's laws and the baselines. No pymunk, no pygame here.

A controller sees an :class:`Observation` (sonar ranges, odometry pose, goal, clock)
and returns an :class:`Action`; it never sees ground truth.
"""

from .base import Action, Controller, Limits, Observation, make_controller

__all__ = ["Action", "Controller", "Limits", "Observation", "make_controller"]
