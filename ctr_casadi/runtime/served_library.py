"""One model's compiled library as the compiled backend serves it (``codegen.backend``): the
input checks on cached numbers (``FastInputs``), the per-thread warm steppers, and the warm
``model.solve`` that returns a ``LazySolution`` whose state arrays and stability margin are
evaluated by the compiled graph / shooting Jacobian only when first read.

Its own module because this is the hot path of a warm ``model.solve`` (a few microseconds of
Python around one foreign call), while ``backend`` holds the backend choice and the dispatch.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ..description.loads import Loads
from ..description.robot import Actuation
from ..models.base import ShapeModel
from ..models.certificate import certificate
from ..models.solution import LazySolution
from ..numerics.stability import stability_margin
from ..numerics.status import SolveStatus
from .generated_model import GeneratedModel
from .stepper import _STATUS_BY_VALUE


#: ``Solution.strategy`` of a converged warm step, by stage.
STRATEGIES = ("warm-step-0", "warm-step-1", "warm-step-2", "warm-step-3")


class FastInputs:
    """The shape checks of ``ShapeModel.encode`` (types, lengths, tip-force tubes) on numbers
    cached per model, and the load vector cached per ``Loads`` object: a few microseconds. The
    rules on the values (beta order, tips, point-force locations) are judged by the generated
    validity Function inside the warm step (``layout.validity``, the same Function ``encode``
    uses); an INVALID_INPUT step is answered by ``encode``'s ValueError that names the rule."""

    def __init__(self, model: ShapeModel):
        self.model, self.n = model, model.n_tubes
        self.loads: dict = {}

    def load_entry(self, loads):
        """(loads, load vector) of valid-index ``loads``, or None."""
        if not isinstance(loads, Loads) or any(not 0 <= i < self.n for i in loads.tip_forces):
            return None
        if len(self.loads) > 64:
            self.loads.clear()
        entry = self.loads[id(loads)] = (loads, self.model.load_layout.encode(loads))
        return entry

    def encode(self, actuation, loads):
        """(q, w) for the model's robot, the values not yet judged (see the class docstring);
        ``encode``'s ValueError for a wrong type or size."""
        loads = _NO_LOADS if loads is None else loads
        entry = self.loads.get(id(loads))
        if entry is None or entry[0] is not loads:
            entry = self.load_entry(loads)
        if entry is None or not isinstance(actuation, Actuation) or len(actuation.alpha) != self.n \
                or len(actuation.beta) != self.n:
            self.model.encode(actuation, loads)  # raises the ValueError that names the field
            raise AssertionError("fast input checks disagree with ShapeModel.encode")  # pragma: no cover
        return np.array(actuation.alpha + actuation.beta), entry[1]

    def reject(self, actuation, loads) -> None:
        """Raise ``encode``'s ValueError for inputs the generated validity rejected."""
        self.model.encode(actuation, loads)
        raise AssertionError("the generated validity rejected inputs ShapeModel.encode accepts")  # pragma: no cover


_NO_LOADS = Loads()


class ModelLibrary:
    """One model's library and its per-thread warm steppers."""

    def __init__(self, model: ShapeModel, generated: GeneratedModel):
        self.model, self.generated = model, generated
        self.inputs = FastInputs(model)
        self.warm = generated.settings.with_warm_step
        self.local = threading.local()
        self.graph = generated.compiled("graph")
        self.graph_slots = tuple((self.graph.index_in(name), name) for name in self.graph.name_in)
        self.states_index = self.graph.index_out("states")
        n_z = model.n_unknowns
        self.make_solution = LazySolution.maker(
            model.state_fields, model=model.name, tip_position=np.zeros(3), tip_rotation=np.eye(3), converged=False,
            residual_norm=np.inf, iterations=-1, unknowns=np.zeros(n_z))

    def stepper(self):
        """This thread's (stepper, a view of the z its last converged step returned, or None)."""
        local = self.local
        if not hasattr(local, "stepper"):
            local.stepper, local.latest = self.generated.stepper(), None
        return local.stepper, local.latest

    def warm_solve(self, actuation, loads, guess):
        """One warm step from ``guess`` (module docstring) as a ``Solution``, judged if it
        converged: ``stable`` from the step's branch test (its carried matrix) and, where the step
        does not continue a vouched-for root, the stability certificate (``certificate``):

        * a step from a guess that is not the unknowns this thread's previous converged step
          returned (a user's guess, a snapped neighbour: the stepper restarts), or one the carried
          Jacobian's chord stage did not finish (stage 1 or 2: the unknowns moved out of its
          reach, or the full solve ran), is certified; one that fails is UNSTABLE (``reason``
          names the arc length) and is not carried on;
        * a stage-0 step from the previous converged step's unknowns is not: ``stable`` then says
          that it continues, by chord steps with the carried Jacobian and no det-sign change, a
          chain of such steps that starts at a certified root (``certificate_margin`` nan).

        ``stability_margin`` comes from the exact shooting Jacobian when first read (it costs more
        than the step); an UNSTABLE one is judged by the caller on the exact Jacobian (``_judge``)."""
        start = time.perf_counter()
        q, w = self.inputs.encode(actuation, loads)
        stepper, latest = self.stepper()
        chained = _same_vector(guess, latest)
        if not chained:
            stepper.reset(self.model._check_guess(guess))
        (z, tip_position, tip_rotation, _), (_, stage, norm, chord, status) = stepper.outputs(stepper.run(q, w))
        status, last = _STATUS_BY_VALUE[int(status[0])], int(stage[0])
        # whether the step's answer is the cold solve's (stage 3, policy.warm_step): read by the backend
        self.local.cold_ran, self.local.stage = last == 3, last
        if status is SolveStatus.INVALID_INPUT:
            self.local.latest = None
            self.inputs.reject(actuation, loads)
        converged, checked = status is SolveStatus.CONVERGED, None
        root = status in (SolveStatus.CONVERGED, SolveStatus.SNAPPED)  # a stable root (SNAPPED: past a fold)
        if root and z.size and (not chained or stage[0] > 0):
            checked = self.certificate(z, q, w, self.generated.design_vector)
            if checked is not None and checked.refuted:
                status, converged, root = SolveStatus.UNSTABLE, False, False
        elapsed = time.perf_counter() - start
        self.local.latest = z if converged else None  # the stepper's buffer: what it starts from
        point = _WarmPoint(self, z.copy(), q, w)
        judged = root and z.size
        values = {
            "tip_position": tip_position.copy(), "tip_rotation": tip_rotation.copy(), "converged": converged,
            "status": status, "residual_norm": float(norm[0]), "iterations": int(chord[0]), "unknowns": point.z,
            "strategy": (STRATEGIES[last] + ("+snap" if status is SolveStatus.SNAPPED else "")) if root else "failed",
            "solve_time_s": elapsed,
            "actuation": actuation, "loads": loads, "stable": True if judged else None}
        if checked is not None:
            values.update(certificate_margin=checked.margin, certificate_failure=checked.failure,
                          stable=not checked.refuted)
        return self.make_solution(point.states, point.margin if judged else None, values)

    @property
    def settings(self):
        """The library's ``CodegenSettings``."""
        return self.generated.settings

    def point(self, solution, robot):
        """(z, q, w, p) of a solution for the library's functions, or None (a specialized library
        cannot take another robot)."""
        if robot is None:
            (q, w), p = self.inputs.encode(solution.actuation, solution.loads), self.generated.design_vector
        elif self.generated.specialized:
            return None
        else:
            q, w, p = self.model.encode(solution.actuation, solution.loads, robot)
        return np.asarray(solution.unknowns, dtype=float).ravel(), q, w, p

    def judge_point(self, z, q, w, p):
        """(shooting Jacobian, stability certificate or None) at unknowns z, computed in C."""
        workspace = self.generated.evaluate("shooting_jacobian", z=z, q=q, w=w, p=p)
        return np.array(workspace.out("jacobian")), self.certificate(z, q, w, p)

    def certificate(self, z, q, w, p):
        """The stability certificate (``models.certificate``) of unknowns z at (q, w, p) on the
        Jacobi fields the library computes in C (role "states_jacobian"; the numpy part in
        Python), or None (a library without the role, a model without a certificate, a tip
        moment)."""
        if "states_jacobian" not in self.generated.function_names:
            return None
        workspace = self.generated.evaluate("states_jacobian", z=z, q=q, w=w, p=p)
        d_states = np.array(workspace.out("jacobian"))[self.model.n_unknowns:]
        return certificate(self.model, z, q, w, p, (np.array(workspace.out("states")), d_states))

    def solve(self, actuation, loads, guess, robot):
        """The full generated solve (cold, or from a guess where the library has no warm step, or
        for another ``robot``), or None (a specialized library cannot take another robot); the
        backend sends warm calls to ``warm_solve``."""
        if robot is not None and self.generated.specialized:
            return None
        return self.generated.solve(actuation, loads, guess=guess, robot=robot)


def _same_vector(guess, latest) -> bool:
    """Whether ``guess`` holds exactly the numbers of ``latest`` (a float64 vector or None)."""
    return (latest is not None and isinstance(guess, np.ndarray) and guess.dtype == latest.dtype
            and guess.shape == latest.shape and guess.tobytes() == latest.tobytes())


class _WarmPoint:
    """One warm step's (z, q, w): the state matrix (compiled graph) and the stability margin (the
    compiled exact shooting Jacobian's smallest singular value), each evaluated when first read
    (``LazySolution``); the arrays are copies no one changes."""

    __slots__ = ("library", "z", "q", "w")

    def __init__(self, library: ModelLibrary, z, q, w):
        self.library, self.z, self.q, self.w = library, z, q, w

    def states(self) -> np.ndarray:
        library = self.library
        workspace = library.graph.local()
        values = {"z": self.z, "q": self.q, "w": self.w, "p": library.generated.design_vector}
        for index, name in library.graph_slots:
            workspace.inputs[index][:] = values[name]
        workspace.run()
        return np.array(workspace.out(library.states_index))

    def margin(self) -> float:
        generated = self.library.generated
        workspace = generated.evaluate("shooting_jacobian", z=self.z, q=self.q, w=self.w, p=generated.design_vector)
        return stability_margin(np.array(workspace.out("jacobian")))
