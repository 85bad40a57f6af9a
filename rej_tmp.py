import sys, numpy as np, casadi as ca, ctr_casadi as cc
from ctr_casadi.codegen.backend import using
from ctr_casadi.policy.fallback import unrejected_stages
from ctr_casadi.policy.pieces import _unloaded
from ctr_casadi.policy.ramp import ramp_function
from studies.cold_starts.configurations import configurations, study_robots
settings = cc.codegen.CodegenSettings()
N0 = unrejected_stages(settings)
bad = {"table2": [71, 4763, 387], "table5": [2354, 326, 1501, 1507, 3582, 4446]}
rng = np.random.default_rng(1)
for label, robot in study_robots().items():
    model = cc.PCSModel(robot.robot, pieces_per_section=5, order=2, point_force_slots=0, coarse_twin=True)
    twin = model.continuation_model
    newton = cc.codegen.rootfinder(twin, settings)
    ramp = ramp_function(twin, settings, cc.codegen.rootfinder(twin, settings, max_iter=settings.corrector_max_iter),
                         newton.get_function("jac_g_x"))
    drawn = configurations(robot, 5000, seed=0)
    sample = sorted(set(rng.choice(5000, 150, replace=False)) | set(bad[label]))
    hist = {}
    for k in sample:
        actuation, _, loads = drawn[k]
        q, w, p = twin.encode(actuation, loads)
        w_free = np.asarray(_unloaded(twin, ca.DM(w))).ravel()
        z_free = twin.solve(actuation).unknowns
        _, reached, solves, t, _, failed, _ = ramp(z_free, q, q, w_free, w, p)
        rej = int(solves) - N0 if float(reached) else -1
        if k in bad[label]:
            print(label, k, "BAD rejections", rej, "load number", twin.load_number_function(q, w, p))
        else:
            hist[rej] = hist.get(rej, 0) + 1
    print(label, "sample hist (rejections: count)", dict(sorted(hist.items())))
