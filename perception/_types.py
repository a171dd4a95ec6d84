"""Value types and the :class:`Segmenter` protocol (no torch here)."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from automaton.errors import MissingExtraError, TaskvetError

FLOAT32_MAX = float(np.finfo(np.float32).max)  # the networks compute in float32

__all__ = [
    "ACTIONS",
    "ACTION_NAMES",
    "FLOAT32_MAX",
    "Estimate",
    "FeatureDimensionError",
    "MissingExtraError",
    "PerceptionError",
    "Segmenter",
    "check_frame",
    "require_torch",
]

#: The eight actions of the pick-and-place task (thesis table 5.1), in class-index order.
ACTIONS: tuple[str, ...] = ("A01", "A02", "A03", "A04", "A05", "A06", "A07", "A08")

#: Human-readable names of :data:`ACTIONS`.
ACTION_NAMES: dict[str, str] = {
    "A01": "MS moves to the ring",
    "A02": "MS picks the ring",
    "A03": "MS moves the ring to the exchange area",
    "A04": "AS moves toward the ring",
    "A05": "AS grasps the ring and MS leaves the ring",
    "A06": "AS moves with the ring to the correct delivery area",
    "A07": "AS drops the ring in the corresponding target",
    "A08": "AS moves back to the starting position",
}


class PerceptionError(TaskvetError, ValueError):
    """Something the perception package was given cannot be used (file, model, argument)."""


class FeatureDimensionError(PerceptionError):
    """A segmenter was built or loaded for a feature dimension that does not fit."""


def _missing_torch() -> MissingExtraError:
    return MissingExtraError("the TiFC network needs torch, which is not installed", "perception")


def require_torch() -> None:
    """Raise :class:`MissingExtraError` unless torch can be imported (without importing it)."""
    if "torch" in sys.modules:
        if sys.modules["torch"] is None:  # blocked on purpose (tests, minimal installs)
            raise _missing_torch()
        return
    if importlib.util.find_spec("torch") is None:
        raise _missing_torch()


@dataclass(frozen=True, slots=True)
class Estimate:
    """One frame's action estimate, as the supervisor consumes it.

    Attributes
    ----------
    t : float
        Time of the frame, seconds.
    action : str or None
        The most probable action (one of :data:`ACTIONS`), ``None`` when ``valid`` is false.
    alpha : float or None
        Confidence: the top softmax probability (thesis section 5.2), in ``[0, 1]``;
        ``None`` when ``valid`` is false.
    probs : tuple of float
        The full probability vector over :data:`ACTIONS` (empty when invalid).
    valid : bool
        False when the frame could not be used (wrong shape, NaN/inf, time not increasing).
    reason : str
        Why the estimate is invalid; empty when valid.
    """

    t: float
    action: str | None
    alpha: float | None
    probs: tuple[float, ...]
    valid: bool
    reason: str = ""

    @classmethod
    def invalid(cls, t: float, reason: str) -> Estimate:
        """Build an invalid estimate (the supervisor then fails safe)."""
        return cls(t=t, action=None, alpha=None, probs=(), valid=False, reason=reason)

    @classmethod
    def from_probs(cls, t: float, probs: npt.ArrayLike) -> Estimate:
        """Build a valid estimate from a probability vector over :data:`ACTIONS`."""
        p = np.asarray(probs, dtype=np.float64).reshape(-1)
        k = int(np.argmax(p))
        alpha = min(1.0, max(0.0, float(p[k])))
        return cls(
            t=t,
            action=ACTIONS[k],
            alpha=alpha,
            probs=tuple(float(x) for x in p),
            valid=True,
        )

    def to_trace(self) -> dict[str, object]:
        """The supervisor's trace sample ``{"t", "action", "alpha"}``; alpha null if invalid
        (then ``_reason``, an annotation the supervisor ignores, says why)."""
        out: dict[str, object] = {"t": self.t, "action": self.action, "alpha": self.alpha}
        if not self.valid:
            out["_reason"] = self.reason
        return out


@runtime_checkable
class Segmenter(Protocol):
    """Anything that turns a stream of feature frames into :class:`Estimate` values.

    A replayed trace, a stub or the TiFC network can stand in for each other. ``update`` must
    never raise on a bad frame: it returns an invalid :class:`Estimate` with a reason instead.
    """

    @property
    def feature_dim(self) -> int:
        """Number of features per frame."""
        ...

    def update(self, features: npt.ArrayLike, t: float) -> Estimate:
        """Consume one frame observed at time ``t`` (seconds) and estimate the current action."""
        ...

    def reset(self) -> None:
        """Forget the history (start of a new stream)."""
        ...


def check_frame(
    features: object, t: object, feature_dim: int, last_t: float | None
) -> tuple[npt.NDArray[np.float32] | None, str]:
    """Validate one frame; return ``(frame, "")`` or ``(None, reason)``. Never raises."""
    try:
        tf = float(t)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None, f"time {t!r} is not a number"
    if not np.isfinite(tf):
        return None, f"time {tf!r} is not finite"
    if last_t is not None and tf <= last_t:
        return None, f"time {tf!r} does not increase (previous frame at {last_t!r})"
    try:
        x = np.asarray(features, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return None, f"features are not numeric ({exc})"
    if x.shape != (feature_dim,):
        return None, f"features have shape {x.shape}, expected ({feature_dim},)"
    if not np.all(np.isfinite(x)):
        bad = [i for i in range(feature_dim) if not np.isfinite(x[i])]
        return None, f"features contain NaN or inf at indices {bad}"
    # the network computes in float32: a finite float64 beyond its range would become inf
    if x.size and float(np.abs(x).max()) > FLOAT32_MAX:
        bad = [i for i in range(feature_dim) if abs(x[i]) > FLOAT32_MAX]
        return None, f"features too large for float32 at indices {bad}"
    return x.astype(np.float32), ""
