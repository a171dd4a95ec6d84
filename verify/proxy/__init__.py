"""The 2D proxy of the task: the pymunk scene, the closed loop of supervisor and MPC over a
trace (``replay``) or with a scripted surgeon (``episodes``: perception's data and the
experiment), its endoscope (``camera``: frames for the vision networks), the MPC's look-ahead
confidence (``lookahead``), and its pictures.

It imports ``automaton``, ``mpc`` and ``perception``; pymunk is imported in ``scene`` only,
lazily, so importing this package stays light.
"""

from mpc import segment_distance
from verify.proxy.episodes import Episode, EpisodeTick, SceneSnapshot, Surgeon, run_episode
from verify.proxy.pictures import PictureError, write_animation, write_timeline
from verify.proxy.replay import Outcome, Replay, ReplayConfig, ReplayError, features, replay
from verify.proxy.scene import Layout, PickAndPlace, Scene

__all__ = [
    "Episode",
    "EpisodeTick",
    "Layout",
    "Outcome",
    "PickAndPlace",
    "PictureError",
    "Replay",
    "ReplayConfig",
    "ReplayError",
    "Scene",
    "SceneSnapshot",
    "Surgeon",
    "features",
    "replay",
    "run_episode",
    "segment_distance",
    "write_animation",
    "write_timeline",
]
