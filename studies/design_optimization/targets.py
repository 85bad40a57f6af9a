"""The target sets of the design study: a ring around the insertion axis, a random set inside a
cylindrical region, and a circle beyond the exit of an access corridor. Points in metres, base
frame, one row per target.
"""

from __future__ import annotations

import numpy as np


def ring(count: int, centre, radius: float, depth_spread: float) -> np.ndarray:
    """``count`` targets evenly spread in azimuth on a ring of ``radius`` around the insertion
    axis through ``centre``, alternating between z = centre -+ ``depth_spread``."""
    k = np.arange(count)
    phi = 2 * np.pi * k / count
    centre = np.asarray(centre, dtype=float)
    return np.column_stack([
        centre[0] + radius * np.cos(phi),
        centre[1] + radius * np.sin(phi),
        centre[2] + depth_spread * np.where(k % 2 == 0, -1.0, 1.0),
    ])


def random_in_cylinder(count: int, centre, radius: float, half_height: float, seed: int) -> np.ndarray:
    """``count`` targets uniform in the cylinder of ``radius`` (about the insertion axis through
    ``centre``) and half-height ``half_height`` around it (seeded)."""
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, count))  # uniform in the disc
    phi = rng.uniform(0.0, 2 * np.pi, count)
    depth = rng.uniform(-1.0, 1.0, count) * half_height
    centre = np.asarray(centre, dtype=float)
    return np.column_stack([centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi), centre[2] + depth])


def target_points(settings) -> np.ndarray:
    """(K, 3) targets of a ``DesignSettings``: its ``target_set`` with its parameters."""
    K = settings.target_count
    if settings.target_set == "ring":
        return ring(K, settings.target_centre, settings.target_radius, settings.target_depth_spread)
    if settings.target_set == "random":
        return random_in_cylinder(K, settings.target_centre, settings.target_radius, settings.target_depth_spread,
                                  settings.target_seed)
    return settings.corridor.targets_beyond(K, settings.corridor_target_distance, settings.corridor_target_spread)
