"""retarget: live body motion from one colour camera to a MuJoCo avatar as MPEG-4 BAP/FAP."""

from __future__ import annotations

import os

# Headless rendering by default: MuJoCo picks its GL backend when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

from retarget.exceptions import RetargetError

__all__ = ["RetargetError", "__version__"]
