"""The backbone between a model's nodes, for drawing and for users who read the shape.

A model's graph returns its state at the nodes only (piece corners of the PCS/PCC chain, RK4 steps
of the Cosserat model). Between two nodes the PCS and PCC backbones are exact circular arcs of
the Bishop frame: R(t) = R_j exp(t [w]x), w the rotation vector of R_j^T R_{j+1}, and
p(t) = p_j + R_j h int_0^t exp(s [w]x) e3 ds. ``sample_between_nodes`` puts ``samples`` points on
each such arc (t = 1/samples, ..., 1), so that a 60 mm section of five pieces is drawn as a smooth
curve, not as a polyline of chords. For the Cosserat nodes the same arcs interpolate the RK4
solution to well below drawing resolution. Nodes at the same arc length (zero-length segments,
e.g. unused point-force slots at s = 0) are dropped first: they carry no backbone.

Angles and torsions are interpolated linearly between nodes (the PCS steps them linearly).
"""

from __future__ import annotations

import numpy as np


def _skew(w: np.ndarray) -> np.ndarray:
    """[w]x of each row of w (k, 3) -> (k, 3, 3)."""
    z = np.zeros(len(w))
    return np.stack([np.stack([z, -w[:, 2], w[:, 1]], -1),
                     np.stack([w[:, 2], z, -w[:, 0]], -1),
                     np.stack([-w[:, 1], w[:, 0], z], -1)], -2)


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices (k, 3, 3) -> (k, 3), for angles below pi."""
    cos_angle = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos_angle)
    axial = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    small = angle < 1e-6
    scale = np.where(small, 1.0 + angle**2 / 6.0, angle / np.where(small, 1.0, np.sin(angle)))
    return axial * scale[:, None]


def _arc_terms(angle: np.ndarray):
    """(sin x / x, (1 - cos x) / x^2, (x - sin x) / x^3) with Taylor series near 0."""
    small = angle < 1e-4
    x = np.where(small, 1.0, angle)
    a = np.where(small, 1 - angle**2 / 6, np.sin(x) / x)
    b = np.where(small, 0.5 - angle**2 / 24, (1 - np.cos(x)) / x**2)
    c = np.where(small, 1 / 6 - angle**2 / 120, (x - np.sin(x)) / x**3)
    return a, b, c


def sample_between_nodes(arc_length, position, frames, twist_angle, torsion, samples: int) -> dict:
    """Backbone arrays sampled on the arcs between consecutive nodes (module docstring).

    Inputs per node: arc_length (N,), position (N, 3), frames (N, 3, 3), twist_angle and torsion
    (N, n). Returns the same keys with ``samples`` points per node interval (the nodes kept), and
    ``nodes``: the index of each kept node in the returned arrays.
    """
    keep = np.concatenate([[True], np.diff(arc_length) > 0])
    s, p, R = arc_length[keep], position[keep], frames[keep]
    theta, tau = twist_angle[keep], torsion[keep]
    if samples == 1 or len(s) < 2:
        return {"arc_length": s, "position": p, "frames": R, "twist_angle": theta, "torsion": tau,
                "nodes": np.arange(len(s))}
    relative = np.einsum("kji,kjl->kil", R[:-1], R[1:])  # R_j^T R_{j+1}
    w = rotation_log(relative)
    t = np.arange(1, samples + 1) / samples  # (S,)
    wt = w[:, None, :] * t[None, :, None]  # (k, S, 3): rotation vector up to t
    angle = np.linalg.norm(wt, axis=-1)
    a, b, c = _arc_terms(angle)
    W = _skew(wt.reshape(-1, 3)).reshape(*wt.shape, 3)
    W2 = W @ W
    eye = np.eye(3)
    rotations = eye + a[..., None, None] * W + b[..., None, None] * W2
    h = np.diff(s)[:, None]
    # h int_0^t exp(s[w]x) e3 ds = h t (I + b W + c W^2) e3 with W = [w t]x
    integral = (eye + b[..., None, None] * W + c[..., None, None] * W2)[..., :, 2] * (h * t)[..., None]
    local = np.einsum("kij,ksj->ksi", R[:-1], integral)
    # Close each arc exactly on the next node (the model's own step may differ from the arc by
    # round-off or, for RK4 nodes, by the integration error): blend the end mismatch linearly.
    mismatch = p[1:] - (p[:-1] + local[:, -1])
    points = p[:-1, None, :] + local + mismatch[:, None, :] * t[None, :, None]
    frame_samples = np.einsum("kij,ksjl->ksil", R[:-1], rotations)
    out = {
        "arc_length": np.concatenate([s[:1], (s[:-1, None] + h * t).ravel()]),
        "position": np.concatenate([p[:1], points.reshape(-1, 3)]),
        "frames": np.concatenate([R[:1], frame_samples.reshape(-1, 3, 3)]),
    }
    for name, values in (("twist_angle", theta), ("torsion", tau)):
        between = values[:-1, None, :] + (values[1:] - values[:-1])[:, None, :] * t[None, :, None]
        out[name] = np.concatenate([values[:1], between.reshape(-1, values.shape[1])])
    out["nodes"] = np.arange(len(s)) * samples
    return out
