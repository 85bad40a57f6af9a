"""Generated C (temporary single module, being split)."""
from ._old_codegen import *  # noqa
from ._old_codegen import (CodegenSettings, GeneratedModel, _build_hash, _rootfinder, default_build_dir, generate,
                           generated_function_roles, solve_functions, warm_step_function)
