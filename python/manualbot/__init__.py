"""manualbot: learn household tasks from an instruction manual and a human demonstration.

Stages (see ARCHITECTURE.md): ``instructions`` -> ``plan``; ``tracking`` -> ``segmentation`` ->
``dmp``; ``perception``; ``kinematics``; ``execute`` joins them on a robot backend.
"""

from __future__ import annotations

from manualbot._core import __version__

__all__ = ["__version__"]
