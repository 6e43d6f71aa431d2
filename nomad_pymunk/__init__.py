"""nomad_pymunk: a Nomad 200 sonar-robot simulator on pymunk, and the reference
implementation of Egerstedt & Hu, "A hybrid control approach to action coordination for
mobile robots".

Light to import: the heavy modules (pymunk, scipy, pygame, matplotlib) load on use.
"""

__version__ = "0.1.0"
