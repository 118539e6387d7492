"""Internal: read-only NumPy arrays for the frozen dataclasses (parameters, states, configurations)."""

from __future__ import annotations

import numpy as np


def readonly(a, shape=None) -> np.ndarray:
    """A float64 copy of ``a`` (reshaped to ``shape`` if given) that cannot be written to."""
    out = np.array(a, dtype=float)
    if shape is not None:
        out = out.reshape(shape)
    out.setflags(write=False)
    return out
