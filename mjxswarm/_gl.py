"""Headless OpenGL default for mujoco, chosen before mujoco is first imported.

mujoco reads MUJOCO_GL once, when it is imported, and fails to import at all when it
names a backend whose library is missing. So: only when the user set neither MUJOCO_GL
nor DISPLAY and mujoco is not imported yet, pick OSMesa, else EGL, and only one whose
library is installed. Both the MJX backend and the renderer call this first, so the
first of them to import mujoco decides, whichever order a program (or pytest) uses.
"""
from __future__ import annotations

import ctypes.util
import os
import sys


def default_gl() -> None:
    if "mujoco" in sys.modules or os.environ.get("MUJOCO_GL") or os.environ.get("DISPLAY"):
        return
    for backend, lib in (("osmesa", "OSMesa"), ("egl", "EGL")):
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return


def import_mujoco():
    """`import mujoco` after `default_gl()`; returns the module."""
    default_gl()
    import mujoco
    return mujoco
