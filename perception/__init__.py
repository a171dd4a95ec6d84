"""Action segmentation feeding the supervisor: the TiFC network (thesis chapter 3).

The supervisor consumes one :class:`Estimate` per frame from anything that follows the
:class:`Segmenter` protocol: the causal TiFC network, a replayed trace, or a stub.

Tutorial
--------
Without torch you still get the interface, the metrics and the benchmark generator:

>>> from perception import ACTIONS, Estimate, ReplaySegmenter
>>> seg = ReplaySegmenter([("A01", 0.9), ("A02", 0.7)], feature_dim=9)
>>> seg.update([0.0] * 9, t=0.0).action
'A01'
>>> seg.update([float("nan")] * 9, t=0.1).valid      # a bad frame never raises
False

With the extra installed (``pip install 'taskvet[perception]'``)::

    from perception import load_segmenter
    seg = load_segmenter("models/tifc.pt")       # causal TiFC, temperature-calibrated
    est = seg.update(features, t)                # Estimate(t, action, alpha, probs, valid, reason)
    seg.reset()

``alpha`` is the top softmax probability (thesis section 5.2); ``action`` its class.

The vision networks of the thesis's ablation (kClass, ResNet, sResNet, skResNet, EdSkResNet)
load the same way and stream :class:`perception.vision.Observation` values (an RGB frame from
the proxy's camera and the kinematic frame); their inputs (motion history image, kinematic
window, look-ahead labels, the data set file) live in :mod:`perception.vision`.

The network classes and functions (``TiFC``, ``EDTCN``, ``StreamingSegmenter``, ``save_model``,
``load_model``, ``set_threads``) are loaded on first access, so ``import perception`` (and
``from perception import *``) works without torch; touching them without torch raises
:class:`MissingExtraError`, which says how to install the extra. Metrics live in
:mod:`perception.metrics`, the benchmark in :mod:`perception.synthetic`, the motion model in
:mod:`perception.motion`, the commands in :mod:`perception.commands`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from perception._config import NetworkConfig, receptive_field
from perception._replay import ReplaySegmenter
from perception._types import (
    ACTION_NAMES,
    ACTIONS,
    Estimate,
    FeatureDimensionError,
    MissingExtraError,
    PerceptionError,
    Segmenter,
    require_torch,
)
from perception.synthetic import FEATURES, Trial, generate_benchmark

if TYPE_CHECKING:  # provided lazily by __getattr__ (they need torch)
    from perception._network import EDTCN as EDTCN
    from perception._network import StreamingSegmenter as StreamingSegmenter
    from perception._network import TiFC as TiFC
    from perception._network import load_model as load_model
    from perception._network import save_model as save_model
    from perception._network import set_threads as set_threads
    from perception._vision_net import VisionSegmenter as VisionSegmenter

__all__ = [
    "ACTIONS",
    "ACTION_NAMES",
    "FEATURES",
    "Estimate",
    "FeatureDimensionError",
    "MissingExtraError",
    "NetworkConfig",
    "PerceptionError",
    "ReplaySegmenter",
    "Segmenter",
    "Trial",
    "generate_benchmark",
    "load_segmenter",
    "receptive_field",
]

_LAZY = ("EDTCN", "TiFC", "StreamingSegmenter", "load_model", "save_model", "set_threads")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        require_torch()
        from perception import _network

        return getattr(_network, name)
    if name == "VisionSegmenter":
        require_torch()
        from perception import _vision_net

        return _vision_net.VisionSegmenter
    raise AttributeError(f"module 'perception' has no attribute {name!r}")


def load_segmenter(
    path: str, feature_dim: int | None = None
) -> StreamingSegmenter | VisionSegmenter:
    """Load a saved causal network (``torch.load(weights_only=True)``) as a :class:`Segmenter`.

    A kinematic network (TiFC, ED-TCN) streams feature frames; a vision network (kClass,
    ResNet, sResNet, skResNet, EdSkResNet) streams :class:`perception.vision.Observation`
    values (RGB frame and kinematics).

    Parameters
    ----------
    path : str
        A file written by :func:`save_model` (``taskvet perception train``) or by
        ``taskvet perception train --network NAME``.
    feature_dim : int, optional
        The feature dimension the caller will send; a mismatch is a clear error now rather
        than invalid estimates later.

    Raises
    ------
    MissingExtraError
        torch is not installed (``pip install 'taskvet[perception]'``).
    FeatureDimensionError
        ``feature_dim`` differs from the model's.
    PerceptionError
        The file is missing, is not a perception model, or its model is not causal.
    """
    require_torch()
    from perception import _vision_net

    return _vision_net.load_any_segmenter(path, feature_dim)
