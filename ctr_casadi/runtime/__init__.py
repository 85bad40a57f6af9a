"""Calling a compiled library from Python: ``ctypes_api`` (``CompiledFunction``, per-thread
``Workspace``), ``generated_model`` (``GeneratedModel``: a library's solves, Jacobians and warm
steps as ``Solution``s), ``stepper`` (``WarmStepper``: the controller step that carries z and J),
``served_library`` (one model's library as the backend of ``model.solve`` serves it). Building a
library is ``ctr_casadi.codegen``.
"""
