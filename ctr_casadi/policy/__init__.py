"""The solve policy, defined once as CasADi graphs on a model's graph: the solve (validation,
fast_newton, the cold-start rule, the load and rotation ramps, the coarse twin and its polish,
the judgement: ``solve``, ``ramp``, ``det_sign``), the controller's warm step (``warm_step``) and
the batch chain (``batch_chain``), with their settings (``settings.CodegenSettings``, extending
``numerics.settings.SolverSettings``). ``codegen`` generates them as C; ``vm_library`` evaluates the
same Functions in CasADi's VM where nothing is compiled, so ``model.solve`` follows one policy on
both backends.
"""
