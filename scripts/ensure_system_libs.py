"""Import the compiled dependencies; install the Debian package of any missing shared library.

open3d's wheel links libusb-1.0 (Debian: libusb-1.0-0) and some minimal images lack the GL or
OpenMP runtimes. Installs with apt-get when running as root (or with password-less sudo);
otherwise stops with the exact command to run.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

MODULES = ["numpy", "scipy", "torch", "trimesh", "pymeshlab", "robust_laplacian", "potpourri3d", "open3d", "mujoco"]
# MuJoCo's offscreen renderer (the physics run's picture strip) loads Mesa's EGL at run time, so no
# import fails without it: probe for the libraries themselves
RENDER_LIBRARIES = {"libEGL.so.1": "libegl1", "libEGL_mesa.so.0": "libegl-mesa0"}

# shared-object name -> Debian package
DEBIAN_PACKAGES = {
    "libusb-1.0.so.0": "libusb-1.0-0",
    "libGL.so.1": "libgl1",
    "libEGL.so.1": "libegl1",
    "libOpenGL.so.0": "libopengl0",
    "libGLU.so.1": "libglu1-mesa",
    "libgomp.so.1": "libgomp1",
    "libX11.so.6": "libx11-6",
    "libXext.so.6": "libxext6",
    "libXrender.so.1": "libxrender1",
    "libSM.so.6": "libsm6",
    "libICE.so.6": "libice6",
    "libglib-2.0.so.0": "libglib2.0-0",
    "libdbus-1.so.3": "libdbus-1-3",
    "libxkbcommon.so.0": "libxkbcommon0",
    "libfontconfig.so.1": "libfontconfig1",
    "libfreetype.so.6": "libfreetype6",
    "libstdc++.so.6": "libstdc++6",
}
MISSING = re.compile(r"([\w.+-]+\.so[\w.]*): cannot open shared object file")


def missing_library(module: str) -> str | None:
    """Return the missing shared library that stops `module` importing, or None if it imports."""
    proc = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True)
    if proc.returncode == 0:
        return None
    match = MISSING.search(proc.stderr)
    if match is None:
        sys.exit(f"setup: 'import {module}' failed:\n{proc.stderr.strip()}")
    return match.group(1)


def root_prefix() -> list[str] | None:
    if os.geteuid() == 0:
        return []
    if shutil.which("sudo") and subprocess.run(["sudo", "-n", "true"], capture_output=True).returncode == 0:
        return ["sudo"]
    return None


def apt_install(package: str, updated: list[bool]) -> bool:
    prefix = root_prefix()
    if prefix is None or shutil.which("apt-get") is None:
        return False
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    if not updated[0]:
        subprocess.run([*prefix, "apt-get", "update", "-q"], env=env, capture_output=True)
        updated[0] = True
    print(f"setup: installing system package {package}", file=sys.stderr)
    return subprocess.run([*prefix, "apt-get", "install", "-y", "-q", package], env=env,
                          capture_output=True).returncode == 0


def main() -> int:
    updated = [False]
    for module in MODULES:
        for _ in range(8):  # one module can miss several libraries, one per import attempt
            lib = missing_library(module)
            if lib is None:
                break
            package = DEBIAN_PACKAGES.get(lib)
            if package is None:
                print(f"setup: 'import {module}' needs the system library {lib}; find its package with "
                      f"'apt-file search {lib}' and install it", file=sys.stderr)
                return 1
            if not apt_install(package, updated):
                print(f"setup: 'import {module}' needs {lib}; run: sudo apt-get install -y {package}",
                      file=sys.stderr)
                return 1
        else:
            print(f"setup: could not make 'import {module}' work", file=sys.stderr)
            return 1
    for lib, package in RENDER_LIBRARIES.items():
        if not has_library(lib) and not apt_install(package, updated):
            # not fatal: physics runs work, only their pictures are missing (and say so)
            print(f"setup: warning: {lib} is missing, so physics runs write no pictures; run: "
                  f"sudo apt-get install -y {package}", file=sys.stderr)
    return 0


def has_library(name: str) -> bool:
    import ctypes
    try:
        ctypes.CDLL(name)
        return True
    except OSError:
        return False


if __name__ == "__main__":
    sys.exit(main())
