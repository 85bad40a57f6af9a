"""``ctr_casadi.presets``: the paper's robots, loads and paths, the name docs/conventions.md uses.

The presets live in the description layer (``ctr_casadi.description.presets``). Importing this
module gives that same module object, so ``import ctr_casadi.presets``, ``cc.presets`` and
``ctr_casadi.description.presets`` are one module (one set of presets, one place to patch): the
import system returns what ``sys.modules`` holds under this name once the module has run.
"""

import sys

from .description import presets as _presets

sys.modules[__name__] = _presets
