"""The vision side of perception without torch: observations, rendered trials, the motion
history image, kinematic windows, and the data set file.

An :class:`Observation` is what a vision segmenter's ``update(frame, t)`` takes: one RGB
frame from the endoscope (``(H, W, 3)`` uint8) and the kinematic frame of the same instant
(``(D,)``, laid out like :data:`perception.synthetic.FEATURES`). A :class:`VisionTrial` is a
recorded stream of them with per-frame labels; the frames are rendered by the proxy's camera
(``verify.proxy.camera``), so perception never renders anything itself.

The motion history image (thesis section 5.2) is a fourth image channel over a window of
``T`` seconds: :class:`MotionHistory` keeps, per pixel, ``H_t = max(m_t, H_(t-1) - 1/N)``
with ``N = T * fps`` frames and ``m_t`` the soft-thresholded absolute difference of
consecutive grey frames, so a pixel that moved ``k`` frames ago reads ``1 - k/N`` and fades to
zero after ``T`` seconds. It is causal and incremental (one frame in, one image out, constant
memory).

>>> import numpy as np
>>> mh = MotionHistory(window_s=2.0, fps=10.0)
>>> still = np.zeros((8, 8, 3), np.uint8)
>>> moved = still.copy(); moved[2:4, 2:4] = 255
>>> float(mh.update(still).max()), float(mh.update(moved)[3, 3])
(0.0, 1.0)
>>> round(float(mh.update(moved)[3, 3]), 2)  # one frame later, 1/20 faded
0.95
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from perception._types import ACTIONS, PerceptionError

__all__ = [
    "NETWORKS",
    "MotionHistory",
    "Observation",
    "VisionConfig",
    "VisionTrial",
    "enhanced_frame",
    "enhanced_frames",
    "kinematic_windows",
    "load_dataset",
    "motion_history",
    "save_dataset",
    "shift_labels",
]

#: The networks of the ablation (thesis table 5.2), in the table's order.
NETWORKS: tuple[str, ...] = ("kClass", "ResNet", "sResNet", "skResNet", "EdSkResNet")

_GREY = np.array([0.299, 0.587, 0.114])
_FORMAT = "taskvet-vision-dataset-1"


class Observation(NamedTuple):
    """One instant as a vision segmenter sees it: the RGB frame and the kinematics."""

    image: npt.NDArray[np.uint8]
    kinematics: npt.NDArray[np.float32]


@dataclass(frozen=True, slots=True)
class VisionTrial:
    """One rendered recording.

    Attributes
    ----------
    user, index : int
        Which simulated user, and which of that user's trials.
    frames : numpy.ndarray
        ``(T, H, W, 3)`` uint8 RGB frames.
    kinematics : numpy.ndarray
        ``(T, D)`` float32 kinematic frames.
    labels : numpy.ndarray
        ``(T,)`` int64 indices into :data:`perception.ACTIONS`.
    fps : float
        Frame rate; frame ``i`` is at ``i / fps`` seconds.
    source : str
        Where the frames and labels came from (generator, seeds, camera), for provenance.
    """

    user: int
    index: int
    frames: npt.NDArray[np.uint8] = field(repr=False)
    kinematics: npt.NDArray[np.float32] = field(repr=False)
    labels: npt.NDArray[np.int64] = field(repr=False)
    fps: float = 10.0
    source: str = ""

    def __post_init__(self) -> None:
        n = len(self.labels)
        if self.frames.ndim != 4 or self.frames.shape[-1] != 3 or len(self.frames) != n:
            raise PerceptionError(
                f"trial user {self.user} #{self.index}: frames of shape {self.frames.shape}, "
                f"expected ({n}, H, W, 3)"
            )
        if self.kinematics.ndim != 2 or len(self.kinematics) != n:
            raise PerceptionError(
                f"trial user {self.user} #{self.index}: kinematics of shape "
                f"{self.kinematics.shape}, expected ({n}, D)"
            )


@dataclass(frozen=True, slots=True)
class VisionConfig:
    """Everything needed to rebuild a vision network before loading its weights.

    Attributes
    ----------
    network : str
        One of :data:`NETWORKS`.
    image_size : int
        Side of the square input frames, pixels.
    widths : tuple of int
        The backbone: a 3x3 stride-2 stem of ``widths[0]`` channels, then one residual basic
        block (two 3x3 convolutions, batch norm, identity or 1x1 projection shortcut) of stride
        2 per further width, then global average pooling.
    window : int
        Kinematic frames the network sees (the last ``window``: 2 s at 10 fps).
    kinematic_dim : int
        ``D``, kinematic features per frame.
    hidden : int
        Width of the kinematic branch and of the fused feature vector (what EdSkResNet's
        temporal filter reads).
    mhi_window_s : float
        Window of the motion history image, seconds.
    temperature : float
        Softmax temperature (1 until calibrated).
    kinematic_mean, kinematic_std : tuple of float
        Kinematic normalisation, fitted on the training users.
    fps : float
        Frame rate the network was trained at.
    lookahead_s : float
        How far ahead the labels it was trained on look (0: the current action).
    """

    network: str
    image_size: int = 96
    widths: tuple[int, ...] = (16, 24, 32, 48)
    window: int = 20
    kinematic_dim: int = 9
    hidden: int = 64
    n_classes: int = len(ACTIONS)
    mhi_window_s: float = 2.0
    temperature: float = 1.0
    kinematic_mean: tuple[float, ...] = field(default=())
    kinematic_std: tuple[float, ...] = field(default=())
    fps: float = 10.0
    lookahead_s: float = 0.0

    def __post_init__(self) -> None:
        if self.network not in NETWORKS:
            raise PerceptionError(f"network={self.network!r} is unknown; use one of {NETWORKS}")
        if self.image_size < 16 or len(self.widths) < 2 or any(w < 1 for w in self.widths):
            raise PerceptionError(
                f"image_size={self.image_size}, widths={self.widths}: need >= 16 px and at "
                "least two positive widths"
            )
        if self.window < 1 or self.kinematic_dim < 1 or self.hidden < 1:
            raise PerceptionError("window, kinematic_dim and hidden must be positive")
        if not self.temperature > 0:
            raise PerceptionError(f"temperature={self.temperature!r} must be > 0")
        for name in ("kinematic_mean", "kinematic_std"):
            v = getattr(self, name)
            if v and len(v) != self.kinematic_dim:
                raise PerceptionError(
                    f"{name} has {len(v)} values for kinematic_dim={self.kinematic_dim}"
                )

    @property
    def channels(self) -> int:
        """Image channels the network reads: 0 (kinematics only), 3 (RGB), 4 (RGB + MHI)."""
        return {"kClass": 0, "ResNet": 3}.get(self.network, 4)

    @property
    def uses_kinematics(self) -> bool:
        """Whether the kinematic window is an input."""
        return self.network in ("kClass", "skResNet", "EdSkResNet")

    def with_(self, **changes: Any) -> VisionConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)

    def to_json(self) -> str:
        """Serialise (sorted keys)."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> VisionConfig:
        """Parse :meth:`to_json` output; a bad document raises :class:`PerceptionError`."""
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise PerceptionError(f"vision config is not JSON ({exc})") from exc
        if not isinstance(raw, dict):
            raise PerceptionError("vision config must be a JSON object")
        unknown = sorted(set(raw) - set(cls.__dataclass_fields__))
        if unknown:
            raise PerceptionError(f"vision config has unknown keys {unknown}")
        for key in ("widths", "kinematic_mean", "kinematic_std"):
            if key in raw:
                raw[key] = tuple(raw[key])
        try:
            return cls(**raw)
        except TypeError as exc:
            raise PerceptionError(f"vision config is incomplete ({exc})") from exc


class MotionHistory:
    """Causal, incremental motion history image over ``window_s`` seconds (see module doc).

    ``threshold`` is the grey-level change (0..1) below which a pixel counts as still; the
    motion strength rises linearly from there to 1 at twice the threshold, so sensor noise
    (a few grey levels) leaves no history.
    """

    def __init__(self, window_s: float = 2.0, fps: float = 10.0, threshold: float = 0.05) -> None:
        if not window_s > 0 or not fps > 0:
            raise PerceptionError(f"window_s={window_s!r} and fps={fps!r} must be positive")
        self.frames = max(1, round(window_s * fps))
        self.threshold = float(threshold)
        self._last: npt.NDArray[np.float32] | None = None
        self._history: npt.NDArray[np.float32] | None = None

    def reset(self) -> None:
        """Forget the history (start of a new stream)."""
        self._last = None
        self._history = None

    def update(self, image: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
        """Push one RGB frame; return the motion history image ``(H, W)`` in ``[0, 1]``."""
        grey = (np.asarray(image, dtype=np.float32) @ _GREY.astype(np.float32)) / 255.0
        if self._last is None or self._history is None or self._last.shape != grey.shape:
            self._last = grey
            self._history = np.zeros_like(grey)
            return self._history.copy()
        diff = np.abs(grey - self._last)
        moved = np.clip(diff / self.threshold - 1.0, 0.0, 1.0)
        self._history = np.maximum(moved, self._history - 1.0 / self.frames)
        np.maximum(self._history, 0.0, out=self._history)
        self._last = grey
        history = np.asarray(self._history, dtype=np.float32).copy()
        return history


def motion_history(
    frames: npt.NDArray[np.uint8], window_s: float = 2.0, fps: float = 10.0
) -> npt.NDArray[np.float32]:
    """The motion history image of every frame of a stream, ``(T, H, W)`` (the same values
    as feeding :class:`MotionHistory` frame by frame)."""
    mh = MotionHistory(window_s, fps)
    return np.stack([mh.update(f) for f in frames]) if len(frames) else np.zeros((0, 1, 1),
                                                                                np.float32)


def enhanced_frame(image: npt.NDArray[np.uint8],
                   mhi: npt.NDArray[np.float32]) -> npt.NDArray[np.uint8]:
    """The network's 4-channel input ``(H, W, 4)`` uint8: RGB, then the motion history image
    quantised to 0..255 (the same quantisation online and in training)."""
    q = np.rint(np.clip(mhi, 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.concatenate([np.asarray(image, dtype=np.uint8), q[..., None]], axis=-1)


def enhanced_frames(
    frames: npt.NDArray[np.uint8], window_s: float = 2.0, fps: float = 10.0
) -> npt.NDArray[np.uint8]:
    """:func:`enhanced_frame` of every frame of a stream, ``(T, H, W, 4)``."""
    mh = MotionHistory(window_s, fps)
    return np.stack([enhanced_frame(f, mh.update(f)) for f in frames])


def kinematic_windows(kinematics: npt.NDArray[np.float32], window: int) -> npt.NDArray[np.float32]:
    """For every frame ``t`` the last ``window`` kinematic frames ``(T, window, D)``, the first
    frame repeated before the stream starts (causal: frame ``t`` sees nothing after ``t``)."""
    x = np.asarray(kinematics, dtype=np.float32)
    idx = np.arange(len(x))[:, None] + np.arange(-window + 1, 1)[None, :]
    out: npt.NDArray[np.float32] = x[np.clip(idx, 0, None)]
    return out


def shift_labels(labels: npt.NDArray[np.int64], frames: int) -> npt.NDArray[np.int64]:
    """Look-ahead labels: frame ``t`` gets the label of frame ``t + frames`` (the last label
    repeated at the end), so a network trained on them predicts ``frames`` ahead."""
    if frames < 0:
        raise PerceptionError(f"look-ahead of {frames} frames: must be >= 0")
    y = np.asarray(labels, dtype=np.int64)
    out: npt.NDArray[np.int64] = y[np.minimum(np.arange(len(y)) + frames, len(y) - 1)]
    return out


def save_dataset(trials: Sequence[VisionTrial], path: str | Path) -> None:
    """Write trials to one ``.npz`` (uncompressed arrays plus a JSON index)."""
    arrays: dict[str, Any] = {}
    index = []
    for k, tr in enumerate(trials):
        arrays[f"frames_{k}"] = tr.frames
        arrays[f"kinematics_{k}"] = tr.kinematics
        arrays[f"labels_{k}"] = tr.labels
        index.append({"user": tr.user, "index": tr.index, "fps": tr.fps, "source": tr.source})
    meta = {"format": _FORMAT, "actions": list(ACTIONS), "trials": index}
    arrays["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("wb") as fh:
        np.savez(fh, **arrays)


def load_dataset(path: str | Path) -> tuple[VisionTrial, ...]:
    """Read a file written by :func:`save_dataset`; a bad file raises :class:`PerceptionError`."""
    p = Path(path)
    if not p.is_file():
        raise PerceptionError(f"data set {str(p)!r} does not exist; render one first")
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta"]).decode())
            if meta.get("format") != _FORMAT:
                raise PerceptionError(f"{str(p)!r} is not a vision data set ({_FORMAT})")
            return tuple(
                VisionTrial(
                    user=int(m["user"]),
                    index=int(m["index"]),
                    frames=z[f"frames_{k}"],
                    kinematics=z[f"kinematics_{k}"],
                    labels=z[f"labels_{k}"],
                    fps=float(m["fps"]),
                    source=str(m["source"]),
                )
                for k, m in enumerate(meta["trials"])
            )
    except PerceptionError:
        raise
    except (OSError, ValueError, KeyError) as exc:
        raise PerceptionError(f"cannot read data set {str(p)!r}: {exc}") from exc
