"""The 2D proxy of the task: the pymunk scene, the closed loop of supervisor and MPC over a
trace, and its pictures.

It imports ``automaton``, ``mpc`` and ``perception``; pymunk is imported in ``scene`` only,
lazily, so importing this package stays light.
"""

from mpc import segment_distance
from verify.proxy.pictures import PictureError, write_animation, write_timeline
from verify.proxy.replay import Outcome, Replay, ReplayConfig, ReplayError, features, replay
from verify.proxy.scene import Layout, PickAndPlace, Scene

__all__ = [
    "Layout",
    "Outcome",
    "PickAndPlace",
    "PictureError",
    "Replay",
    "ReplayConfig",
    "ReplayError",
    "Scene",
    "features",
    "replay",
    "segment_distance",
    "write_animation",
    "write_timeline",
]
