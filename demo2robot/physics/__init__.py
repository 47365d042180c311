"""Physics-simulated execution (MuJoCo): the real arms' commands streamed into a simulated scene."""

import os
import sys

# headless Linux: Mesa's EGL renders offscreen without a display (MuJoCo reads this at import)
if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")
