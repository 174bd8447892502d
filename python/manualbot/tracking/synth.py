"""Moved: the synthetic demonstrator is world side now, :mod:`manualbot.sim.demonstrator`.

Kept so ``from manualbot.tracking.synth import render_demo`` keeps working.
"""

from manualbot.sim.demonstrator import FPS, MARKER_RADIUS, NoiseModel, demo_truth, render_demo

__all__ = ["FPS", "MARKER_RADIUS", "NoiseModel", "demo_truth", "render_demo"]
