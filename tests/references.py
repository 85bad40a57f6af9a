"""Closed-form references shared by the tests (one place, as in PyElastica)."""

from __future__ import annotations

import numpy as np


def transition_points(robot, actuation) -> np.ndarray:
    """Sorted tube tips and curvature starts on the exposed robot (numeric)."""
    tips = actuation.tip_arc_lengths(robot)
    starts = [max(t.straight_length - b, 0.0) for t, b in zip(robot.tubes, actuation.beta)]
    return np.unique(np.concatenate([[0.0], tips, starts]))


def tubes_at(robot, actuation, s: float):
    """(present, curved) at arc length s: tube i exists there (s < l_i) and is in its curved part
    (s > Ls_i - beta_i), as boolean arrays over the tubes."""
    present = actuation.tip_arc_lengths(robot) > s
    curved = np.array([s > t.straight_length - beta for t, beta in zip(robot.tubes, actuation.beta)])
    return present, curved


def internal_force(robot, actuation, loads, s: float) -> np.ndarray:
    """Internal force n(s) [N], base frame, of the robot in any shape: the sum of every force
    applied beyond s (global force balance of the part beyond s). Tip forces act at l_i, point
    forces at their s_k (one at s itself is not beyond it), the distributed force on (s, l_1] and
    each tube's weight rho_i A_i g on (s, l_i]."""
    tips = actuation.tip_arc_lengths(robot)
    force = np.zeros(3)
    for tube, f in loads.tip_forces.items():
        if tips[tube] > s:
            force += f
    for position, f in loads.point_forces:
        if position > s:
            force += f
    if loads.distributed_force is not None:
        force += np.asarray(loads.distributed_force) * max(tips[0] - s, 0.0)
    if loads.gravity is not None:
        for tube, tip in zip(robot.tubes, tips):
            force += tube.area * tube.density * np.asarray(loads.gravity) * max(tip - s, 0.0)
    return force


def section_curvatures(robot, actuation):
    """[(start, end, curvature)] of the unloaded robot with all alpha equal: in each section the
    curvature is the bending-stiffness-weighted mean of the precurvatures present."""
    points = transition_points(robot, actuation)
    sections = []
    for a, b in zip(points[:-1], points[1:]):
        ei = np.array([t.bending_stiffness for t in robot.tubes])
        present, curved = tubes_at(robot, actuation, 0.5 * (a + b))
        kappa = np.array([t.precurvature for t in robot.tubes]) * curved
        sections.append((a, b, float(np.sum(ei * kappa * present) / np.sum(ei * present))))
    return sections


def circular_arc_chain(robot, actuation) -> dict:
    """Tip position and tangent of the unloaded robot with all alpha equal (planar arcs)."""
    alpha = actuation.alpha[0]
    assert np.allclose(actuation.alpha, alpha), "closed form needs all alpha equal"
    lateral, axial, heading = 0.0, 0.0, 0.0  # in the bending plane; heading from the z axis
    for a, b, k in section_curvatures(robot, actuation):
        length = b - a
        if abs(k) < 1e-14:
            lateral += length * np.sin(heading)
            axial += length * np.cos(heading)
        else:
            new_heading = heading + k * length
            lateral += (np.cos(heading) - np.cos(new_heading)) / k
            axial += (np.sin(new_heading) - np.sin(heading)) / k
            heading = new_heading
    # The precurvature at angle theta bends the tangent toward (cos theta, sin theta, 0).
    direction = np.array([np.cos(alpha), np.sin(alpha), 0.0])
    tip = lateral * direction + np.array([0.0, 0.0, axial])
    tangent = np.sin(heading) * direction + np.array([0.0, 0.0, np.cos(heading)])
    return {"tip_position": tip, "tip_tangent": tangent}


def cantilever_tip_deflection(force: float, length: float, bending_stiffness: float) -> float:
    """Small-deflection cantilever under a transverse tip force: F L^3 / (3 E I)."""
    return force * length**3 / (3.0 * bending_stiffness)


def elastica_cantilever_tip(force: float, length: float, bending_stiffness: float) -> dict:
    """Exact large-deflection cantilever (first mode) under a dead tip force perpendicular to the
    unloaded rod (Timoshenko's elliptic-integral solution). The rod starts along +z, the force
    acts along +x. Returns the tip position (x, z) and the tip angle phi_L from z.

    With 1 + sin(phi) = 2 k^2 sin^2(psi), 2 k^2 = 1 + sin(phi_L):
        L sqrt(F/EI) = int_{psi0}^{pi/2} dpsi / sqrt(1 - k^2 sin^2 psi),  sin psi0 = 1/(k sqrt 2)
        x_tip = sqrt(EI/F) int (2 k^2 sin^2 psi - 1) / sqrt(1 - k^2 sin^2 psi) dpsi
        z_tip = sqrt(2 EI sin(phi_L) / F)
    """
    nodes, weights = np.polynomial.legendre.leggauss(400)

    def integral(integrand, a, b):
        x = 0.5 * (b - a) * nodes + 0.5 * (b + a)
        return 0.5 * (b - a) * np.sum(weights * integrand(x))

    def length_of(sin_tip):
        k = np.sqrt(0.5 * (1 + sin_tip))
        psi0 = np.arcsin(1 / (k * np.sqrt(2)))
        return np.sqrt(bending_stiffness / force) * integral(
            lambda psi: 1 / np.sqrt(1 - k**2 * np.sin(psi) ** 2), psi0, np.pi / 2
        )

    lo, hi = 0.0, 1.0 - 1e-15
    for _ in range(200):  # bisection: length_of grows monotonically with the tip angle
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if length_of(mid) < length else (lo, mid)
    sin_tip = 0.5 * (lo + hi)
    k = np.sqrt(0.5 * (1 + sin_tip))
    psi0 = np.arcsin(1 / (k * np.sqrt(2)))
    x_tip = np.sqrt(bending_stiffness / force) * integral(
        lambda psi: (2 * k**2 * np.sin(psi) ** 2 - 1) / np.sqrt(1 - k**2 * np.sin(psi) ** 2), psi0, np.pi / 2
    )
    z_tip = np.sqrt(2 * bending_stiffness * sin_tip / force)
    return {"x": float(x_tip), "z": float(z_tip), "tip_angle": float(np.arcsin(sin_tip))}


def skew(v) -> np.ndarray:
    """Cross-product matrix [v]x."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def matrix_exponential(a) -> np.ndarray:
    """exp(a) by scaling and squaring of a 30-term Taylor series (numpy only, ~1e-16 relative)."""
    a = np.asarray(a, dtype=float)
    squarings = max(0, int(np.ceil(np.log2(max(np.linalg.norm(a, 1), 1e-300)))) + 1)
    scaled = a / 2.0**squarings
    result, term = np.eye(a.shape[0]), np.eye(a.shape[0])
    for k in range(1, 30):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def constant_strain_arc(u, length: float):
    """(rotation, displacement) of a rod piece of constant strain u (3,) over ``length``, in the
    frame of its start: the exponential of the twist [[u]x, e3; 0, 0] (no shear, no stretch)."""
    twist = np.zeros((4, 4))
    twist[:3, :3] = skew(np.asarray(u, dtype=float))
    twist[2, 3] = 1.0
    g = matrix_exponential(twist * length)
    return g[:3, :3], g[:3, 3]


def torsionally_rigid_chain(robot, actuation) -> dict:
    """Tip pose of the unloaded, torsionally rigid robot (theta_i = alpha_i): each section is an arc
    whose curvature vector is the bending-stiffness-weighted mean of the precurvature vectors
    present, u = sum EI_i k_i [-sin a_i, cos a_i, 0] / sum EI_i (the PCC model of the paper)."""
    points = transition_points(robot, actuation)
    ei = np.array([t.bending_stiffness for t in robot.tubes])
    alpha = np.asarray(actuation.alpha)
    rotation, position = np.eye(3), np.zeros(3)
    for a, b in zip(points[:-1], points[1:]):
        present, curved = tubes_at(robot, actuation, 0.5 * (a + b))
        kappa = np.array([t.precurvature for t in robot.tubes]) * curved * present
        u = np.array([np.sum(ei * kappa * -np.sin(alpha)), np.sum(ei * kappa * np.cos(alpha)), 0.0])
        u /= np.sum(ei * present)
        piece_rotation, piece_displacement = constant_strain_arc(u, b - a)
        position = position + rotation @ piece_displacement
        rotation = rotation @ piece_rotation
    return {"tip_position": position, "tip_rotation": rotation}


def stepped_cantilever_compliance(sections) -> np.ndarray:
    """Linear (Euler-Bernoulli) compliance of a clamped, initially straight rod along +z made of
    sections [(start, end, EI)], at its tip L = last end, for a tip force along x and a tip
    moment about y: [[dx/dFx, dx/dMy], [dphi_y/dFx, dphi_y/dMy]] with
        dx/dFx = int (L - s)^2 / EI ds,  dx/dMy = dphi_y/dFx = int (L - s) / EI ds,
        dphi_y/dMy = int 1 / EI ds.
    (The linearization of the geometrically exact rod at the straight shape is this beam.)"""
    length = sections[-1][1]
    c = np.zeros((2, 2))
    for a, b, ei in sections:
        c[0, 0] += ((length - a) ** 3 - (length - b) ** 3) / (3 * ei)
        c[0, 1] += ((length - a) ** 2 - (length - b) ** 2) / (2 * ei)
        c[1, 1] += (b - a) / ei
    c[1, 0] = c[0, 1]
    return c


def base_moment_balance(model, solution, robot, actuation, loads) -> tuple[float, float]:
    """(|m(0) - M|, its bound) at a converged ``solution`` under point loads only (tip forces and a
    tip moment): M = the tip moment + sum of r(l_i) x F_i over the tube tips, the moment of the
    applied loads about the base (global balance of the exposed robot; m(0) from the graph's state
    matrix). The bound is 1e-9 of |M| plus what a residual at the tolerance allows: the residuals
    are curvatures, so tolerance x the sum of the bending stiffnesses (x 10)."""
    assert not loads.point_forces and loads.distributed_force is None and loads.gravity is None
    q, w, p = model.encode(actuation, loads)
    states = np.asarray(model.graph.call({"z": solution.unknowns, "q": q, "w": w, "p": p})["states"])
    s, position = states[model.state_layout.arc_length].ravel(), states[model.state_layout.position].T
    moment = np.zeros(3) if loads.tip_moment is None else np.array(loads.tip_moment, dtype=float)
    tips = actuation.tip_arc_lengths(robot)
    for tube, force in loads.tip_forces.items():
        k = int(np.argmin(np.abs(s - tips[tube])))
        assert abs(s[k] - tips[tube]) <= 1e-12  # every tube tip is a node
        moment += np.cross(position[k], force)
    stiffness = sum(t.bending_stiffness for t in robot.tubes)
    bound = 1e-9 * np.linalg.norm(moment) + 10 * stiffness * model.settings.tolerance
    return float(np.linalg.norm(states[model.state_layout.moment, 0] - moment)), float(bound)


def planar_link_rod_equilibrium(angles, length: float, bending_stiffness: float, tip_force, iterations: int = 50):
    """A planar clamped rod of N rigid links (independent of every model): link j has the tangent
    angle theta_j from the base z axis toward x, its energy is sum EI (theta_j - theta_{j-1})^2 / (2h)
    (theta_0 = 0, the clamp, half a link behind link 1's midpoint: its term over h / 2) minus F . tip with tip = sum h (sin theta_j, cos theta_j) and F =
    (F_x, F_z) a dead load. Newton on the gradient from ``angles`` (N,): the stationary angles, the
    tip (x, z) and the eigenvalues of the energy's Hessian there (numpy, ascending)."""
    theta = np.array(angles, dtype=float)
    n, h = theta.size, length / theta.size
    fx, fz = tip_force
    stiffness = bending_stiffness / h * (2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1))
    stiffness[0, 0], stiffness[-1, -1] = 3 * bending_stiffness / h, bending_stiffness / h
    for _ in range(iterations):
        gradient = stiffness @ theta - h * (fx * np.cos(theta) - fz * np.sin(theta))
        hessian = stiffness + np.diag(h * (fx * np.sin(theta) + fz * np.cos(theta)))
        step = np.linalg.solve(hessian, gradient)
        theta -= step
        if np.max(np.abs(step)) < 1e-13:
            break
    hessian = stiffness + np.diag(h * (fx * np.sin(theta) + fz * np.cos(theta)))
    tip = h * np.array([np.sin(theta).sum(), np.cos(theta).sum()])
    return {"angles": theta, "tip": tip, "eigenvalues": np.linalg.eigvalsh(hessian),
            "gradient": float(np.max(np.abs(stiffness @ theta - h * (fx * np.cos(theta) - fz * np.sin(theta)))))}


def certify_node_by_node(arc_length, config, momentum, ends, end_names=None, tolerance: float = 1e-12):
    """The conjugate-point certificate (``numerics.certificate.certify``) as first written: a Python
    walk over the frames, one small numpy slogdet / solve / eigvals per frame. The reference the
    batched ``certify`` must equal to round-off."""
    from ctr_casadi.numerics.certificate import MAX_PHASE_STEP, Certificate

    def measure_of(U, P):
        if U.size == 0:
            return 1.0
        if not (np.all(np.isfinite(U)) and np.all(np.isfinite(P))):
            return 0.0
        sign, logdet = np.linalg.slogdet(U)
        gram_sign, gram_logdet = np.linalg.slogdet(U.T @ U + P.T @ P)
        if sign == 0 or gram_sign <= 0:
            return 0.0
        return float(sign * np.exp(logdet - 0.5 * gram_logdet))

    def phases_of(U, P):
        A = U + 1j * P
        W = np.linalg.solve(A.T, (U - 1j * P).T).T
        return float(np.angle(np.linalg.det(A))), float(np.sum(np.angle(np.linalg.eigvals(W))))

    def frames():
        swapped = np.zeros(len(ends), dtype=bool)
        for k, s in enumerate(arc_length):
            U, P = config[k].copy(), momentum[k].copy()
            U[swapped], P[swapped] = momentum[k][swapped], -config[k][swapped]
            if s > tolerance:
                yield s, U.copy(), P.copy(), "step"
            for j in np.flatnonzero(~swapped & (s >= ends - tolerance)):
                U[j], P[j] = momentum[k][j], -config[k][j]
                swapped[j] = True
                yield s, U.copy(), P.copy(), f"end {j}"

    arc_length = np.asarray(arc_length, dtype=float).ravel()
    config, momentum = np.asarray(config, dtype=float), np.asarray(momentum, dtype=float)
    ends = np.asarray(ends, dtype=float).ravel()
    names = list(end_names) if end_names is not None else [f"coordinate {j}" for j in range(ends.size)]
    margin, previous = float("inf"), None
    for s, U, P, kind in frames():
        measure = measure_of(U, P)
        where = f"s = {s * 1e3:.3f} mm"
        if kind != "step":
            margin = min(margin, measure)
        if not measure > 0:
            what = "conjugate point" if kind == "step" else f"{names[int(kind.split()[1])]}'s free end not definite"
            return Certificate(False, min(margin, measure), s, f"{what} at {where} (normalized det {measure:.3g})")
        phases = phases_of(U, P)
        if kind == "step" and previous is not None:
            turn = -2.0 * float(np.angle(np.exp(1j * (phases[0] - previous[0]))))
            crossings = (turn - (phases[1] - previous[1])) / (2 * np.pi)
            if abs(turn) > MAX_PHASE_STEP:
                return Certificate(False, float("nan"), s, f"not certified: Jacobi fields too coarsely sampled at "
                                   f"{where} (judged by the det sign alone)", conclusive=False)
            if round(crossings) != 0:
                return Certificate(False, min(margin, -0.0), s,
                                   f"conjugate point of even multiplicity before {where}")
        previous = phases
    return Certificate(True, margin)


def reference_load_continuation(model, corrector, z, q, w_start, w_end, p, settings):
    """An independent numpy loop of the load ramp's rules (``policy.ramp``, the package's one
    continuation loop): tangent predictor dz/dt = -J^-1 dr/dw (w_end - w_start) from the model's
    exact Jacobian, ``corrector(z_guess, q, w, jacobian) -> (z, converged)`` (``jacobian``: the
    exact dr/dz at the last accepted root, which the generated corrector starts Broyden's method
    from), a step accepted if the
    corrector converged, kept the start's det sign and landed within ``max_corrector_ratio``
    (predictor step + 1e-6 (1 + max|z|)) of the prediction; halved on rejection, grown by 1.5 on
    acceptance; at most ``load_continuation_stages`` corrector calls; it fails below
    ``min_continuation_step``. Returns (z, completed)."""
    import casadi as ca

    f = model.residual_function
    z_, q_, w_, p_ = (ca.MX.sym(name, f.sparsity_in(k)) for k, name in enumerate("zqwp"))
    dw_ = ca.MX.sym("dw", f.sparsity_in(2))
    rate = ca.Function("reference_rate", [z_, q_, w_, p_, dw_], [ca.jtimes(f(z_, q_, w_, p_), w_, dw_)])
    dw = np.asarray(w_end, dtype=float) - np.asarray(w_start, dtype=float)

    def path_point(z, w):
        jacobian = np.asarray(model.shooting_jacobian_function(z, q, w, p), dtype=float)
        sign = int(np.linalg.slogdet(jacobian)[0]) if np.all(np.isfinite(jacobian)) else 0
        if sign == 0:
            return 0, np.zeros_like(z), jacobian
        tangent = -np.linalg.solve(jacobian, np.asarray(rate(z, q, w, p, dw), dtype=float).ravel())
        return sign, tangent if np.all(np.isfinite(tangent)) else np.zeros_like(tangent), jacobian

    def inf_norm(v):
        return float(np.max(np.abs(v), initial=0.0))

    z = np.asarray(z, dtype=float).ravel()
    t, dt, calls = 0.0, 1.0 / settings.continuation_steps, 0
    sign, tangent, jacobian = path_point(z, w_start)
    while t < 1.0 and calls < settings.load_continuation_stages and dt >= settings.min_continuation_step:
        t_next = min(1.0, t + dt)
        z_pred = z + (t_next - t) * tangent
        w = np.asarray(w_start) + t_next * dw
        z_try, ok = corrector(z_pred, q, w, jacobian)
        calls += 1
        close = inf_norm(z_try - z_pred) <= settings.max_corrector_ratio * (inf_norm(z_pred - z) + 1e-6 * (1 + inf_norm(z)))
        accepted = False
        if ok and close:
            sign_try, tangent_try, jacobian_try = path_point(z_try, w)
            accepted = sign_try == sign
        if accepted:
            z, t, tangent, jacobian = z_try, t_next, tangent_try, jacobian_try
            dt = min(1.5 * dt, 1.0 - t) if t < 1.0 else dt
        else:
            dt /= 2
    return z, t >= 1.0
