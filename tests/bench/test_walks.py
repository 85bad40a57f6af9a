"""The tail benchmark's random actuator walks (``ctr_casadi.bench.walks``): valid, inside their
box, with the increments they were drawn with wherever no reflection was needed."""

import dataclasses

import numpy as np
import pytest

from ctr_casadi.bench.walks import WalkSettings, random_walk, walk_robots
from ctr_casadi.description.robot import invalid_actuations


@pytest.mark.parametrize("where", walk_robots(), ids=lambda w: w.label)
def test_a_walk_stays_valid_and_in_its_box(where):
    settings = WalkSettings(steps=3000, alpha_step=0.05, beta_step=1e-3, seed=3)
    walk = random_walk(where, settings)
    n = where.robot.n_tubes
    assert walk.shape == (settings.steps, 2 * n)
    np.testing.assert_array_equal(walk[0], where.start)
    assert not invalid_actuations(walk, where.robot).any()
    exposed = np.array([tube.length for tube in where.robot.tubes]) - walk[:, n:]
    low, high = (np.array([box[k] for box in where.exposed]) for k in (0, 1))
    assert (exposed >= low).all() and (exposed <= high).all()
    assert (walk[:, :n] >= where.alpha[0]).all() and (walk[:, :n] <= where.alpha[1]).all()
    # each step is +increment, -increment (reflected) or none, with the generator's increments
    rng = np.random.default_rng(settings.seed)
    scale = np.r_[np.full(n, settings.alpha_step), np.full(n, settings.beta_step)]
    increments = rng.standard_normal((settings.steps - 1, 2 * n)) * scale
    steps = np.diff(walk, axis=0)
    forward = np.isclose(steps, increments, rtol=0, atol=1e-15).all(axis=1)
    backward = np.isclose(steps, -increments, rtol=0, atol=1e-15).all(axis=1)
    still = (steps == 0).all(axis=1)
    assert (forward | backward | still).all()
    assert forward.mean() > 0.5 and backward.any()  # these large steps hit the box now and then


def test_walk_settings_and_start_are_checked():
    with pytest.raises(ValueError, match="steps"):
        WalkSettings(steps=1)
    with pytest.raises(ValueError, match="alpha_step"):
        WalkSettings(alpha_step=0.0)
    where = walk_robots()[0]
    outside = type(where)(where.label, where.robot, where.loads, (0.0, 0.0, 0.0, 0.2, 0.07, 0.06), where.exposed)
    twisted = dataclasses.replace(where, alpha=(0.5, 1.0))  # the start's alpha_1 = 0 is below it
    with pytest.raises(ValueError, match="start"):
        random_walk(outside, WalkSettings(steps=2))
    with pytest.raises(ValueError, match="start"):
        random_walk(twisted, WalkSettings(steps=2))
