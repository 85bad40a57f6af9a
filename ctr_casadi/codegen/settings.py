"""Where libraries are built: ``default_build_dir`` (the user's cache folder by the XDG rule, or
``$CTR_CASADI_BUILD_DIR``). The settings of the generated Functions are
``policy.settings.CodegenSettings``."""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable that overrides the default build folder.
BUILD_DIR_ENV = "CTR_CASADI_BUILD_DIR"
#: The XDG variable of the user's cache folder (``default_build_dir``).
XDG_CACHE_ENV = "XDG_CACHE_HOME"


def default_build_dir() -> Path:
    """``$CTR_CASADI_BUILD_DIR`` if set, else the user's cache folder by the XDG rule:
    ``$XDG_CACHE_HOME/ctr_casadi`` if that variable holds an absolute path (the XDG Base
    Directory spec ignores a relative one), else ``~/.cache/ctr_casadi``. One cache per user,
    whatever the working directory, so every process and checkout finds the libraries built
    before (a build is keyed by its hash: sharing it is safe)."""
    env = os.environ.get(BUILD_DIR_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get(XDG_CACHE_ENV)
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "ctr_casadi"
