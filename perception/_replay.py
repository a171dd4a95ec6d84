"""A stand-in :class:`~perception.Segmenter` that replays fixed estimates (tests, demos)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from perception._types import ACTIONS, Estimate, PerceptionError, check_frame

__all__ = ["ReplaySegmenter"]


class ReplaySegmenter:
    """Replays ``(action, alpha)`` pairs, one per valid frame, then repeats the last one.

    The probability vector puts ``alpha`` on the action and spreads the rest evenly. Frames
    are validated exactly as the network does, so a bad frame gives an invalid estimate.
    """

    def __init__(self, script: Sequence[tuple[str, float]], feature_dim: int) -> None:
        if not script:
            raise PerceptionError("ReplaySegmenter needs at least one (action, alpha) pair")
        for action, alpha in script:
            if action not in ACTIONS:
                raise PerceptionError(f"action {action!r} is not one of {ACTIONS}")
            if not 0.0 <= alpha <= 1.0:
                raise PerceptionError(f"alpha {alpha!r} for {action} must lie in [0, 1]")
        if feature_dim < 1:
            raise PerceptionError(f"feature_dim={feature_dim!r} must be >= 1")
        self._script = list(script)
        self._dim = feature_dim
        self._i = 0
        self._last_t: float | None = None

    @property
    def feature_dim(self) -> int:
        """Number of features per frame."""
        return self._dim

    def reset(self) -> None:
        """Start the script again."""
        self._i = 0
        self._last_t = None

    def update(self, features: npt.ArrayLike, t: float) -> Estimate:
        """Return the next scripted estimate (or an invalid one for a bad frame)."""
        frame, reason = check_frame(features, t, self._dim, self._last_t)
        if frame is None:
            tf = float(t) if isinstance(t, int | float) else float("nan")
            return Estimate.invalid(tf, reason)
        self._last_t = float(t)
        action, alpha = self._script[min(self._i, len(self._script) - 1)]
        self._i += 1
        k = ACTIONS.index(action)
        rest = (1.0 - alpha) / (len(ACTIONS) - 1)
        p = np.full(len(ACTIONS), rest)
        p[k] = alpha
        return Estimate(
            t=float(t),
            action=action,
            alpha=float(alpha),
            probs=tuple(float(v) for v in p),
            valid=True,
        )
