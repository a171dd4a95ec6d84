"""Motion model of a simulated operator: per-user style -> tool-tip path in the plane.

This module is deliberately small and free of anything task-specific, so that the synthetic
benchmark (:mod:`perception.synthetic`) and a 2D proxy's scripted surgeon can share it.

Tutorial
--------
>>> import numpy as np
>>> from perception.motion import UserStyle, reach
>>> style = UserStyle(speed=0.25, curvature=0.1, tremor=0.004, hesitation=0.0, grip_time=0.6)
>>> path = reach((0.1, 0.1), (0.6, 0.4), style, np.random.default_rng(0))
>>> path.shape[1], bool(np.allclose(path[0], (0.1, 0.1), atol=0.05))
(2, True)

A path is sampled at ``fps`` frames per second. It follows a minimum-jerk speed profile along a
bowed (curved) line, with a mid-path hesitation pause with probability ``style.hesitation``,
plus low-pass filtered tremor of standard deviation ``style.tremor``. The nearly still tails of
the profile (under 1% of the way) are cut: such frames read as a hold, which the caller
scripts explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["UserStyle", "grip", "hold", "reach", "sample_styles"]

Array = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class UserStyle:
    """How one simulated user moves.

    Attributes
    ----------
    speed : float
        Mean tool speed along a reach, plane units per second.
    curvature : float
        Signed lateral bow of a reach, as a fraction of its length.
    tremor : float
        Standard deviation of the tool-tip tremor, plane units.
    hesitation : float
        Probability that a reach pauses midway (0..1).
    grip_time : float
        Seconds to close or open the gripper.
    """

    speed: float
    curvature: float
    tremor: float
    hesitation: float
    grip_time: float


def sample_styles(n_users: int, seed: int) -> tuple[UserStyle, ...]:
    """Draw ``n_users`` distinct, deterministic user styles.

    Users are spread over the ranges (speed 0.14-0.34, curvature -0.3..0.3, tremor 0.002-0.012,
    hesitation 0-0.6, grip time 0.4-1.2 s) by a shuffled stratification, so any two differ.
    """
    rng = np.random.default_rng([seed, 7])
    q = (np.arange(n_users) + rng.uniform(0.1, 0.9, size=(5, n_users))) / max(n_users, 1)
    for row in q:
        rng.shuffle(row)
    return tuple(
        UserStyle(
            speed=float(0.14 + 0.20 * q[0, i]),
            curvature=float(-0.3 + 0.6 * q[1, i]),
            tremor=float(0.002 + 0.010 * q[2, i]),
            hesitation=float(0.6 * q[3, i]),
            grip_time=float(0.4 + 0.8 * q[4, i]),
        )
        for i in range(n_users)
    )


def _tremor(n: int, sigma: float, rng: np.random.Generator) -> Array:
    """AR(1)-filtered noise in the plane with stationary standard deviation ``sigma``."""
    a = 0.7
    e = rng.normal(0.0, sigma * np.sqrt(1 - a * a), size=(n, 2))
    out = np.empty((n, 2))
    prev = rng.normal(0.0, sigma, size=2)
    for i in range(n):
        prev = a * prev + e[i]
        out[i] = prev
    return out


def reach(
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    style: UserStyle,
    rng: np.random.Generator,
    fps: float = 10.0,
    speed_factor: float = 1.0,
) -> Array:
    """Tool-tip path from ``start`` to ``goal``, shape ``(n, 2)``, ``n >= 2`` frames.

    Parameters
    ----------
    start, goal : array_like of shape (2,)
        End points in the plane.
    style : UserStyle
        Who is moving.
    rng : numpy.random.Generator
        Source of randomness (duration, bow, hesitation, tremor).
    fps : float
        Sampling rate, frames per second.
    speed_factor : float
        Multiplies ``style.speed`` (e.g. a slower, careful reach carrying an object).
    """
    p0 = np.asarray(start, dtype=np.float64)
    p1 = np.asarray(goal, dtype=np.float64)
    d = p1 - p0
    dist = float(np.hypot(d[0], d[1]))
    duration = dist / (style.speed * speed_factor) * rng.uniform(0.85, 1.15) + 0.3
    n = max(2, round(duration * fps))
    tau = np.linspace(0.0, 1.0, n)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    # the nearly still tails (< 1% of the way) read as a hold, not as part of the reach
    s = np.concatenate([s[:1], s[(s >= 0.01) & (s <= 0.99)], s[-1:]])
    if rng.random() < style.hesitation:
        k = int(np.searchsorted(s, rng.uniform(0.35, 0.65)))
        pause = round(rng.uniform(0.4, 1.5) * fps)
        s = np.concatenate([s[:k], np.full(pause, s[k]), s[k:]])
    perp = np.array([-d[1], d[0]])
    bow = (style.curvature + rng.normal(0.0, 0.05)) * 4.0 * s * (1.0 - s)
    path: Array = p0 + s[:, None] * d + bow[:, None] * perp
    return path + _tremor(len(path), style.tremor, rng)


def hold(
    at: npt.ArrayLike, seconds: float, style: UserStyle, rng: np.random.Generator, fps: float = 10.0
) -> Array:
    """A tool held still at ``at`` for ``seconds`` (at least one frame), with tremor."""
    n = max(1, round(seconds * fps))
    p = np.asarray(at, dtype=np.float64)
    return p + _tremor(n, style.tremor, rng)


def grip(
    start: float, end: float, style: UserStyle, rng: np.random.Generator, fps: float = 10.0
) -> Array:
    """Gripper opening ramp from ``start`` to ``end`` (1 open, 0 closed), shape ``(n,)``."""
    n = max(2, round(style.grip_time * rng.uniform(0.8, 1.25) * fps))
    tau = np.linspace(0.0, 1.0, n)
    out: Array = start + (end - start) * (3 * tau**2 - 2 * tau**3)
    return out
