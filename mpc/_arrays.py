"""Array types that every module of :mod:`mpc` shares (a leaf: it imports only numpy)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["FloatArray", "Point"]

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, ...]
