"""Monte Carlo localisation from the 16 sonar ranges on a known floor plan.

Pure numpy / scipy / scikit-image: no pymunk, no pygame, and nothing from the rest of the
package, so that a controller may use it. :mod:`.likelihood` is the sensor model (a
cone-aware likelihood field), :mod:`.motion` the odometry motion model, :mod:`.mcl` the
particle filter.
"""

from __future__ import annotations

from .likelihood import LikelihoodField, SensorParams, SonarGeometry, SonarLikelihood
from .mcl import (
    Estimate,
    MonteCarloLocalization,
    effective_sample_size,
    estimate,
    low_variance_resample,
)
from .motion import MotionNoise, draw_systematic, odometry_increment, sample_motion, wrap

__all__ = [
    "Estimate",
    "LikelihoodField",
    "MonteCarloLocalization",
    "MotionNoise",
    "SensorParams",
    "SonarGeometry",
    "SonarLikelihood",
    "draw_systematic",
    "effective_sample_size",
    "estimate",
    "low_variance_resample",
    "odometry_increment",
    "sample_motion",
    "wrap",
]
