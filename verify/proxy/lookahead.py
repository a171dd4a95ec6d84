"""Look-ahead confidence for the MPC in the closed loop (thesis sections 4.2 and 5.2).

The supervisor's speed scale is the confidence ``alpha`` of the current reading, and the MPC
holds it constant over its horizon. With a second network trained on labels ``S`` seconds
ahead (``taskvet perception train --lookahead S``), :class:`AheadSegmenter` reads both every
tick: the current one drives the supervisor as before, and the ahead one's confidence gives
the MPC a predicted speed scale over its horizon, interval ``k`` (``k * dt`` seconds ahead)
at

    speed * a_k / alpha,   a_k = alpha + min(1, k * dt / S) * (alpha_S - alpha)

(linear from the current confidence to the predicted one at ``S`` s, held after it), clipped
to ``[0, 1]``. The command applied now stays bounded by the current speed
(:meth:`mpc.MPC.step`'s ``alpha_ahead``), so the option shapes only the plan's tail.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from automaton import TaskvetError

__all__ = ["AheadSegmenter", "LookaheadError", "load_ahead"]


class LookaheadError(TaskvetError, ValueError):
    """A look-ahead network that cannot be used (no look-ahead, or unlike the current one)."""


class AheadSegmenter:
    """The current network and a look-ahead one, read side by side every tick.

    ``now`` and ``ahead`` are segmenters as the loop runs them (a vision network behind
    :class:`verify.proxy.camera.CameraSegmenter`); ``seconds`` is how far ahead ``ahead``'s
    labels are. :meth:`speed_ahead` is the MPC's speed scale over its horizon.
    """

    def __init__(self, now: Any, ahead: Any, seconds: float) -> None:
        if not seconds > 0.0:
            raise LookaheadError(f"look-ahead {seconds} s: the network must look ahead (> 0 s)")
        self.now, self.ahead, self.seconds = now, ahead, float(seconds)
        self.alpha_now: float | None = None
        self.alpha_then: float | None = None

    @property
    def feature_dim(self) -> int:
        """Kinematic features per frame."""
        return int(self.now.feature_dim)

    def reset(self) -> None:
        """Start a new episode (both networks)."""
        self.now.reset()
        self.ahead.reset()
        self.alpha_now = self.alpha_then = None

    def _keep(self, now: Any, then: Any) -> Any:
        self.alpha_now = now.alpha if now.valid else None
        self.alpha_then = then.alpha if then.valid else None
        return now

    def observe(self, world: Any, features: Sequence[float], t: float) -> Any:
        """Both networks read the scene; the current one's estimate is returned."""
        def read(seg: Any) -> Any:
            fn = getattr(seg, "observe", None)
            return fn(world, features, t) if fn is not None else seg.update(features, t)

        return self._keep(read(self.now), read(self.ahead))

    def update(self, features: Any, t: float) -> Any:
        """Both networks read ``features``; the current one's estimate is returned."""
        return self._keep(self.now.update(features, t), self.ahead.update(features, t))

    def speed_ahead(self, speed: float, n: int, dt: float) -> list[float] | None:
        """The speed scale over ``n`` intervals of ``dt`` s, or None (hold ``speed``) when
        either reading is invalid or the current confidence is 0."""
        a0, a1 = self.alpha_now, self.alpha_then
        if a0 is None or a1 is None or a0 <= 0.0 or speed <= 0.0:
            return None
        k = np.arange(n, dtype=np.float64)
        a = a0 + np.minimum(1.0, k * dt / self.seconds) * (a1 - a0)
        return [float(v) for v in np.clip(speed * a / a0, 0.0, 1.0)]


def load_ahead(now_path: str, ahead_path: str) -> AheadSegmenter:
    """The loop's segmenter of network ``now_path`` with look-ahead network ``ahead_path``
    (the same kind of input, trained on labels ahead: its ``lookahead_s`` > 0)."""
    import perception
    from verify.proxy.camera import in_the_loop

    now, ahead = perception.load_segmenter(now_path), perception.load_segmenter(ahead_path)
    seconds = float(getattr(getattr(ahead, "cfg", None), "lookahead_s", 0.0) or 0.0)
    if seconds <= 0.0:
        raise LookaheadError(
            f"{ahead_path}: not a look-ahead network (train one with 'taskvet perception train "
            "--lookahead S', S > 0)")
    kind = (hasattr(getattr(now, "cfg", None), "image_size"),
            hasattr(getattr(ahead, "cfg", None), "image_size"))
    if kind[0] != kind[1]:
        raise LookaheadError(f"{ahead_path} and {now_path}: one reads frames, the other not")
    return AheadSegmenter(in_the_loop(now), in_the_loop(ahead), seconds)
