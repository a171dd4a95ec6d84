"""Model-predictive control of laparoscopic tools (thesis chapter 4).

Each controlled arm holds a tool through a fixed trocar (its remote centre of motion); the
state of an arm is its tip position (2D for the planar proxy, 3D otherwise) followed by θ, the
roll about the shaft, and the model is the single integrator ``x(k+1) = x(k) + Δt·u(k)``. The
tool's shaft is a capsule from the trocar to the tip. :class:`MPC` steers every arm toward its
goal (through Algorithm 1 waypoints when an obstacle blocks the way) while keeping
``‖u_lin‖ ≤ α·u_max``, ``|ω| ≤ α·w_max`` and a clearance of at least ``d_s`` to the other
arms and to every obstacle capsule — at the samples and between them.

A planar example with one arm and a surgeon's tool as a moving obstacle::

    >>> from mpc import MPC, MPCConfig, Capsule, Obstacle
    >>> ctrl = MPC(MPCConfig(trocars=((0.0, 0.12),), horizon=10))
    >>> surgeon = Obstacle(Capsule((0.1, 0.1), (0.01, 0.01), 0.004), velocity_b=(0.0, -0.002))
    >>> res = ctrl.step([-0.03, 0.0, 0.0], [0.03, 0.0, 0.0], alpha=1.0, obstacles=[surgeon])
    >>> res.status.ok, res.u.shape, res.predicted.shape
    (True, (1, 3), (11, 1, 3))
    >>> bool(res.min_clearance >= 0.003 - 1e-9)
    True

Apply ``res.u`` for one ``dt`` (or command ``res.predicted[1]``) and call :meth:`MPC.step`
again with the new state. A failed solve never raises: ``res.status`` is then
``FALLBACK_STOP`` or ``FALLBACK_RETRACT`` and ``res.u`` a safe command; the next call starts
from a fresh solver state. Bad arguments (NaN, alpha outside [0, 1], a negative radius) raise
:class:`MPCInputError`; a bad config raises :class:`MPCConfigError` — both are
``automaton.errors.TaskvetError`` and ``ValueError``.

Two arms in 3D, as in the thesis (state per arm: x, y, z, θ)::

    >>> import numpy as np
    >>> cfg = MPCConfig(trocars=((0.06, 0.0, 0.1), (-0.06, 0.0, 0.1)))
    >>> two = MPC(cfg)
    >>> x = [[0.03, -0.03, 0.0, 0.0], [-0.03, -0.03, 0.0, 0.0]]
    >>> goals = [[0.03, 0.03, 0.0, 0.4], [-0.03, 0.03, 0.0, -0.4]]
    >>> res = two.step(x, goals, alpha=0.5)
    >>> bool(np.linalg.norm(res.u[0, :3]) <= 0.5 * cfg.u_max)  # ‖u_lin‖ ≤ α·u_max
    True
    >>> res.iterations  # first call: the QP is solved twice (re-linearised)
    2

What the controller does each step:

1. waypoints (:func:`plan_waypoint`, Algorithm 1), first come first served between arms;
2. θ in closed form (it is separable: move toward the goal angle at α·w_max);
3. the positions: one sparse QP (two when the goal or alpha jumped) whose collision rows are
   separating planes at the previous plan's closest points, imposed at both ends of every
   interval so the shaft's swept triangle stays clear *between* samples too, and whose speed
   limit is a zonotope inscribed in the ball ‖u‖ ≤ α·u_max (the move is ``G w`` with the box
   ``|w| ≤ α``, so it costs variable bounds rather than rows);
4. an independent check of the first move (sub-sampled exact distances), else the fallback.

Capsule distances go through python-fcl (:func:`capsule_distance`). The per-step work (the
linearisation, Algorithm 1's plane test, the check of the first move) uses batched exact closed
forms, which the tests check against fcl and against dense sampling.
The optimiser goes through CasADi (PIQP for the fast QP, IPOPT for the exact reference,
``MPCConfig(solver="ipopt")``). Both come with the extra ``pip install 'taskvet[mpc]'``;
``import mpc`` itself needs neither and names the extra when one is missing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mpc._segment import segment_distance
from mpc._types import (
    Capsule,
    MissingExtraError,
    MPCConfig,
    MPCConfigError,
    MPCInputError,
    MPCResult,
    MPCStatus,
    Obstacle,
)

if TYPE_CHECKING:
    from mpc._controller import MPC
    from mpc._geometry import CapsuleDistance, capsule_distance
    from mpc._waypoints import plan_waypoint

__all__ = [
    "MPC",
    "Capsule",
    "CapsuleDistance",
    "MPCConfig",
    "MPCConfigError",
    "MPCInputError",
    "MPCResult",
    "MPCStatus",
    "MissingExtraError",
    "Obstacle",
    "capsule_distance",
    "plan_waypoint",
    "segment_distance",
]

_LAZY = {
    "MPC": "mpc._controller",
    "CapsuleDistance": "mpc._geometry",
    "capsule_distance": "mpc._geometry",
    "plan_waypoint": "mpc._waypoints",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'mpc' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
