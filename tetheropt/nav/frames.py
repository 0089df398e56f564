"""Frames of ground navigation: the inertial frame (GCRS, metres) and the LVLH frame of the
reference orbit (``tetheropt.orbit``: x radial, y along-track, z orbit normal).

A point at LVLH position ``p`` and velocity ``w`` (both relative to the reference orbit, in LVLH
axes) is, inertially, ``r = r_ref + C p`` and ``v = v_ref + C (w + ω × p)``, where the columns of
``C`` are the LVLH axes in the inertial frame and ``ω = (r_ref × v_ref)/|r_ref|²`` (LVLH axes:
``[0, 0, |h|/r²]``) is the frame's rate. The one place of this transform: the measurement models,
the filter, the ground sensor and the analysis use it.
"""

from __future__ import annotations

import numpy as np


def lvlh_basis(r_ref: np.ndarray, v_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(C (..., 3, 3), omega (..., 3))``: the LVLH axes as columns in the inertial frame, and the
    frame's angular velocity in LVLH axes, of the reference state ``r_ref, v_ref`` (..., 3)."""
    r = np.asarray(r_ref, float)
    v = np.asarray(v_ref, float)
    h = np.cross(r, v)
    x = r / np.linalg.norm(r, axis=-1, keepdims=True)
    z = h / np.linalg.norm(h, axis=-1, keepdims=True)
    y = np.cross(z, x)
    C = np.stack([x, y, z], axis=-1)
    rate = np.linalg.norm(h, axis=-1) / np.einsum("...i,...i->...", r, r)
    omega = np.zeros(r.shape)
    omega[..., 2] = rate
    return C, omega


def lvlh_to_inertial(r_ref, v_ref, p, w) -> tuple[np.ndarray, np.ndarray]:
    """Inertial ``(r, v)`` of LVLH position ``p`` and velocity ``w`` (module docstring); shapes
    broadcast over leading axes ((..., 3) each)."""
    C, omega = lvlh_basis(r_ref, v_ref)
    p = np.asarray(p, float)
    w = np.asarray(w, float)
    r = np.asarray(r_ref, float) + np.einsum("...ij,...j->...i", C, p)
    v = np.asarray(v_ref, float) + np.einsum("...ij,...j->...i", C, w + np.cross(omega, p))
    return r, v


def inertial_to_lvlh(r_ref, v_ref, r, v) -> tuple[np.ndarray, np.ndarray]:
    """LVLH ``(p, w)`` of inertial ``(r, v)``: the inverse of :func:`lvlh_to_inertial`."""
    C, omega = lvlh_basis(r_ref, v_ref)
    p = np.einsum("...ji,...j->...i", C, np.asarray(r, float) - np.asarray(r_ref, float))
    w = np.einsum("...ji,...j->...i", C, np.asarray(v, float) - np.asarray(v_ref, float)) - np.cross(omega, p)
    return p, w
