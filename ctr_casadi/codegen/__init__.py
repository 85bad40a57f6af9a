"""Generated C (temporary single module, being split)."""
from ._old_codegen import *  # noqa
from ._old_codegen import (WARM_STEP_OUTPUTS, CodegenSettings, GeneratedModel, _build_hash, default_build_dir, generate,
                           generated_function_roles, generated_functions, rootfinder, solve_functions,
                           warm_step_function)
