"""Colours of the recording's markers and of the live view, shared so both look alike.

Unattended time runs green (just seen) through yellow to red (``scale_s`` or longer), the
reading the paper's metric asks for: red points are the ones the head owes a look.
"""

from __future__ import annotations

import numpy as np

__all__ = ["unattended_colors", "KIND_COLORS"]

# RGBA in 0..1.
KIND_COLORS = {
    "table": (0.55, 0.40, 0.25, 0.6),
    "person": (0.30, 0.50, 0.90, 0.6),
    "object": (0.60, 0.60, 0.60, 0.6),
    "other": (0.50, 0.50, 0.50, 0.4),
    "target": (0.0, 0.9, 1.0, 0.9),
    "tour": (0.0, 0.9, 1.0, 0.6),
    "frustum": (0.8, 0.8, 0.8, 0.8),
    "fovea": (1.0, 0.3, 1.0, 1.0),
}


def unattended_colors(unattended: np.ndarray, scale_s: float) -> np.ndarray:
    """(N, 4) RGBA: green at 0 s, yellow at half ``scale_s``, red from ``scale_s`` on."""
    if not scale_s > 0:
        raise ValueError(f"scale_s must be > 0 s, got {scale_s}")
    f = np.clip(np.asarray(unattended, dtype=float) / scale_s, 0.0, 1.0)
    rgba = np.empty((len(f), 4))
    rgba[:, 0] = np.clip(2.0 * f, 0.0, 1.0)
    rgba[:, 1] = np.clip(2.0 * (1.0 - f), 0.0, 1.0)
    rgba[:, 2] = 0.1
    rgba[:, 3] = 1.0
    return rgba
