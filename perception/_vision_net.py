"""The vision networks of the ablation in torch (the package's other torch module).

kClass, ResNet, sResNet and skResNet are per-frame classifiers (:class:`SpatialKinematicNet`);
EdSkResNet is skResNet's fused feature vector filtered in time by a TiFC
(:class:`EdSkResNet`). Everything takes and returns numpy arrays at its edges.

The backbone is a residual network sized for CPU training (ImageNet weights for the thesis's
ResNet34 cannot be downloaded here, so it trains from scratch): a 3x3 stride-2 stem, then one
basic block (3x3 conv, BN, ReLU, 3x3 conv, BN, shortcut, ReLU) of stride 2 per further width;
with the default widths (16, 24, 32, 48) that is 7 convolutions deep (plus 3 projection
shortcuts), 96 x 96 input down to 6 x 6, about 10 M multiply-accumulates per frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from perception._config import NetworkConfig
from perception._network import (
    StreamingSegmenter,
    TiFC,
    build_model,
    estimate_from_logits,
    model_from_payload,
    read_payload,
    write_payload,
)
from perception._types import Estimate, FeatureDimensionError, PerceptionError, check_frame
from perception.vision import MotionHistory, Observation, VisionConfig, enhanced_frame

__all__ = [
    "EdSkResNet",
    "SpatialKinematicNet",
    "VisionModel",
    "VisionSegmenter",
    "build_vision_model",
    "frame_features",
    "frame_logits",
    "load_any_segmenter",
    "load_vision_model",
    "save_vision_model",
    "train_frames",
]

_FORMAT = "taskvet-vision-model-1"
_CHUNK = 64


class _Block(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.c1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.b1 = nn.BatchNorm2d(cout)
        self.c2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.b2 = nn.BatchNorm2d(cout)
        self.short: nn.Module = nn.Identity()
        if stride != 1 or cin != cout:
            self.short = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False),
                                       nn.BatchNorm2d(cout))

    def forward(self, x: Tensor) -> Tensor:
        h = F.relu(self.b1(self.c1(x)))
        out: Tensor = F.relu(self.b2(self.c2(h)) + self.short(x))
        return out


class _Backbone(nn.Module):
    def __init__(self, channels: int, widths: Sequence[int]) -> None:
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(channels, widths[0], 3, 2, 1, bias=False),
                                  nn.BatchNorm2d(widths[0]), nn.ReLU())
        self.blocks = nn.Sequential(
            *(_Block(widths[i], widths[i + 1], 2) for i in range(len(widths) - 1))
        )
        self.out_dim = widths[-1]

    def forward(self, x: Tensor) -> Tensor:
        h = self.blocks(self.stem(x))
        out: Tensor = h.mean(dim=(2, 3))
        return out


class SpatialKinematicNet(nn.Module):
    """Per-frame classifier over the enhanced frame and/or the kinematic window.

    * kClass: two fully connected layers over the flattened, normalised kinematic window.
    * ResNet: the backbone over RGB; sResNet: over RGB + MHI.
    * skResNet (and EdSkResNet's spatial-kinematic part): the backbone over RGB + MHI,
      concatenated with a fully connected embedding of the kinematic window, fused by one
      fully connected layer into the ``hidden``-wide feature vector, then classified.
    """

    def __init__(self, cfg: VisionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.kinematic_dim
        mean = torch.tensor(cfg.kinematic_mean or (0.0,) * d, dtype=torch.float32)
        std = torch.tensor(cfg.kinematic_std or (1.0,) * d, dtype=torch.float32)
        self.register_buffer("kmean", mean)
        self.register_buffer("kstd", std.clamp_min(1e-6))
        flat = cfg.window * d
        self.backbone = _Backbone(cfg.channels, cfg.widths) if cfg.channels else None
        self.kin = nn.Linear(flat, cfg.hidden) if cfg.uses_kinematics else None
        width = (self.backbone.out_dim if self.backbone is not None else 0) + (
            cfg.hidden if self.kin is not None else 0)
        # kClass: fc(window -> hidden) is its first layer, the head its second
        self.fuse = nn.Linear(width, cfg.hidden) if cfg.network != "kClass" else None
        self.head = nn.Linear(cfg.hidden, cfg.n_classes)

    def features(self, images: Tensor, kin: Tensor) -> Tensor:
        """``images`` ``(B, H, W, 4)`` uint8, ``kin`` ``(B, window, D)`` -> ``(B, hidden)``."""
        parts: list[Tensor] = []
        if self.backbone is not None:
            # contiguous NCHW: strided channel slices of NHWC uint8 crash some CPU conv paths
            x = images[..., : self.cfg.channels].permute(0, 3, 1, 2).float().div(255.0)
            x = x.contiguous()
            parts.append(self.backbone(x))
        if self.kin is not None:
            k = (kin - self.get_buffer("kmean")) / self.get_buffer("kstd")
            parts.append(F.relu(self.kin(k.flatten(1))))
        h = torch.cat(parts, dim=1) if len(parts) > 1 else parts[0]
        out: Tensor = F.relu(self.fuse(h)) if self.fuse is not None else h
        return out

    def forward(self, images: Tensor, kin: Tensor) -> Tensor:
        out: Tensor = self.head(self.features(images, kin))
        return out


class EdSkResNet(nn.Module):
    """skResNet's features filtered in time by a TiFC (thesis figure 5.4)."""

    def __init__(self, cfg: VisionConfig, tifc: NetworkConfig) -> None:
        super().__init__()
        if cfg.network != "EdSkResNet":
            raise PerceptionError(f"EdSkResNet needs network='EdSkResNet', got {cfg.network!r}")
        if tifc.feature_dim != cfg.hidden or tifc.kind != "tifc":
            raise PerceptionError(
                f"the temporal filter must be a TiFC over {cfg.hidden} features, got "
                f"{tifc.kind} over {tifc.feature_dim}"
            )
        self.cfg = cfg
        self.sk = SpatialKinematicNet(cfg)
        built = build_model(tifc)
        assert isinstance(built, TiFC)
        self.tifc = built


VisionModel = SpatialKinematicNet | EdSkResNet


def build_vision_model(cfg: VisionConfig, tifc: NetworkConfig | None = None,
                       seed: int = 0) -> VisionModel:
    """A freshly initialised network for ``cfg`` (EdSkResNet also needs its TiFC config)."""
    torch.manual_seed(seed)
    if cfg.network == "EdSkResNet":
        if tifc is None:
            raise PerceptionError("EdSkResNet needs the config of its TiFC")
        return EdSkResNet(cfg, tifc)
    return SpatialKinematicNet(cfg)


def _spatial(model: VisionModel) -> SpatialKinematicNet:
    return model.sk if isinstance(model, EdSkResNet) else model


def _batched(model: SpatialKinematicNet, enhanced: npt.NDArray[np.uint8],
             windows: npt.NDArray[np.float32], head: bool) -> npt.NDArray[np.float64]:
    model.eval()
    outs = []
    with torch.inference_mode():
        for i in range(0, len(enhanced), _CHUNK):
            img = torch.from_numpy(np.ascontiguousarray(enhanced[i : i + _CHUNK]))
            kin = torch.from_numpy(np.ascontiguousarray(windows[i : i + _CHUNK]))
            outs.append(model(img, kin) if head else model.features(img, kin))
    out: npt.NDArray[np.float64] = torch.cat(outs).double().numpy()
    return out


def frame_logits(model: VisionModel, enhanced: npt.NDArray[np.uint8],
                 windows: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
    """Per-frame logits ``(T, C)`` of the spatial-kinematic classifier."""
    return _batched(_spatial(model), enhanced, windows, head=True)


def frame_features(model: VisionModel, enhanced: npt.NDArray[np.uint8],
                   windows: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """Per-frame fused features ``(T, hidden)`` (what EdSkResNet's TiFC reads)."""
    return _batched(_spatial(model), enhanced, windows, head=False).astype(np.float32)


def train_frames(
    model: VisionModel,
    enhanced: npt.NDArray[np.uint8],
    windows: npt.NDArray[np.float32],
    labels: npt.NDArray[np.int64],
    *,
    epochs: int = 6,
    lr: float = 2e-3,
    batch: int = 32,
    seed: int = 0,
    subsample: int = 1,
    progress: Callable[[int, float], None] | None = None,
) -> list[float]:
    """Minibatch AdamW (one-cycle schedule, weight decay 1e-4) on the per-frame cross-entropy
    of the spatial-kinematic classifier. Every epoch visits a fresh random ``1/subsample`` of
    the frames (neighbouring frames at 10 fps are nearly alike), shuffled. Returns the mean
    loss per epoch."""
    net = _spatial(model)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    n = len(labels)
    per_epoch = math.ceil(n / max(1, subsample))
    steps = max(1, epochs * math.ceil(per_epoch / batch))
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps)
    y_all = torch.from_numpy(np.asarray(labels, dtype=np.int64))
    losses: list[float] = []
    for epoch in range(epochs):
        net.train()
        order = rng.permutation(n)[:per_epoch]
        total = 0.0
        for i in range(0, per_epoch, batch):
            pick = np.sort(order[i : i + batch])
            if len(pick) < 2:  # batch norm needs two samples
                continue
            img = torch.from_numpy(enhanced[pick])
            kin = torch.from_numpy(windows[pick])
            opt.zero_grad()
            loss = F.cross_entropy(net(img, kin), y_all[pick])
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(pick)
        losses.append(total / per_epoch)
        if progress is not None:
            progress(epoch, losses[-1])
    net.eval()
    return losses


class VisionSegmenter:
    """A vision network behind the :class:`perception.Segmenter` protocol.

    ``update(frame, t)`` takes an :class:`perception.vision.Observation` (or an
    ``(image, kinematics)`` pair; kClass also takes the kinematics alone). The motion history
    and the kinematic window are kept incrementally (the window starts with its first frame
    repeated, as in training); EdSkResNet's TiFC streams its features through the incremental
    causal step. A bad frame (shape, NaN/inf, time not increasing) gives an invalid
    :class:`Estimate` and leaves the history untouched.
    """

    def __init__(self, model: VisionModel, feature_dim: int | None = None) -> None:
        cfg = model.cfg
        if feature_dim is not None and feature_dim != cfg.kinematic_dim:
            raise FeatureDimensionError(
                f"feature_dim={feature_dim} but the network takes {cfg.kinematic_dim} "
                "kinematic features per frame"
            )
        self.model = model.eval()
        self.cfg = cfg
        self._net = _spatial(model)
        self._mh = MotionHistory(cfg.mhi_window_s, cfg.fps)
        self._tifc = StreamingSegmenter(model.tifc) if isinstance(model, EdSkResNet) else None
        self._window = np.zeros((cfg.window, cfg.kinematic_dim), dtype=np.float32)
        self._last_t: float | None = None
        self._count = 0
        self._blank = np.zeros((1, cfg.image_size, cfg.image_size, 4), dtype=np.uint8)

    @property
    def feature_dim(self) -> int:
        """Kinematic features per frame."""
        return self.cfg.kinematic_dim

    def reset(self) -> None:
        """Forget the history."""
        self._mh.reset()
        self._last_t = None
        self._count = 0
        if self._tifc is not None:
            self._tifc.reset()

    def _split(self, frame: object) -> tuple[object, object | None, str]:
        if isinstance(frame, Observation | tuple) and len(frame) == 2:
            return frame[1], frame[0], ""
        if self.cfg.channels == 0:
            return frame, None, ""
        return None, None, "expected an Observation(image, kinematics)"

    def _image(self, image: object) -> tuple[npt.NDArray[np.uint8] | None, str]:
        s = self.cfg.image_size
        try:
            arr = np.asarray(image)
        except (TypeError, ValueError) as exc:
            return None, f"image is not an array ({exc})"
        if arr.shape != (s, s, 3):
            return None, f"image has shape {arr.shape}, expected ({s}, {s}, 3)"
        if arr.dtype != np.uint8:
            if not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)):
                return None, "image contains NaN, inf or non-numbers"
            if arr.min() < 0 or arr.max() > 255:
                return None, "image values outside 0..255"
            arr = np.rint(arr).astype(np.uint8)
        return arr, ""

    def step_logits(self, image: npt.NDArray[np.uint8] | None,
                    kinematics: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        """Push one validated frame and return the newest frame's raw logits."""
        if self._count == 0:
            self._window[:] = kinematics
        else:
            self._window[:-1] = self._window[1:]
            self._window[-1] = kinematics
        self._count += 1
        if image is not None and self.cfg.channels:
            enh = enhanced_frame(image, self._mh.update(image))[None]
        else:
            enh = self._blank
        with torch.inference_mode():
            img = torch.from_numpy(enh)
            kin = torch.from_numpy(self._window[None])
            if self._tifc is None:
                out: npt.NDArray[np.float64] = self._net(img, kin)[0].double().numpy()
                return out
            feat = self._net.features(img, kin)[0].numpy()
        return self._tifc.step_logits(feat)

    def update(self, frame: object, t: float) -> Estimate:
        """Consume one observation at time ``t``; never raises on a bad frame."""
        kin_raw, image_raw, reason = self._split(frame)
        kin, reason2 = check_frame(kin_raw, t, self.cfg.kinematic_dim, self._last_t) \
            if not reason else (None, reason)
        image = None
        if kin is not None and self.cfg.channels:
            image, reason2 = self._image(image_raw)
        if kin is None or (self.cfg.channels and image is None):
            try:
                tf = float(t)
            except (TypeError, ValueError):
                tf = math.nan
            return Estimate.invalid(tf, reason2)
        try:
            z = self.step_logits(image, kin) / self.cfg.temperature
        except Exception as exc:  # a failing step must not stop the stream
            return Estimate.invalid(float(t), f"network step failed: {exc}")
        self._last_t = float(t)
        return estimate_from_logits(float(t), z)


def save_vision_model(model: VisionModel, path: str | Path) -> None:
    """Save ``{"format", "config", "tifc_config", "state_dict"}`` (no pickled objects)."""
    write_payload({
        "format": _FORMAT,
        "config": model.cfg.to_json(),
        "tifc_config": model.tifc.cfg.to_json() if isinstance(model, EdSkResNet) else "",
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
    }, path)


def load_vision_model(path: str | Path) -> VisionModel:
    """Load a model saved by :func:`save_vision_model` (``torch.load(weights_only=True)``)."""
    return _vision_from_payload(read_payload(path), path)


def _vision_from_payload(payload: dict[str, Any], path: str | Path) -> VisionModel:
    if payload.get("format") != _FORMAT:
        raise PerceptionError(f"{str(path)!r} is not a taskvet vision model ({_FORMAT})")
    cfg = VisionConfig.from_json(str(payload["config"]))
    tifc = NetworkConfig.from_json(payload["tifc_config"]) if payload["tifc_config"] else None
    model = build_vision_model(cfg, tifc)
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise PerceptionError(f"weights in {str(path)!r} do not fit its config ({exc})") \
            from exc
    return model.eval()


def load_any_segmenter(path: str | Path,
                       feature_dim: int | None = None) -> StreamingSegmenter | VisionSegmenter:
    """The streaming segmenter of any saved network: kinematic (TiFC, ED-TCN) or vision."""
    payload = read_payload(path)
    if payload.get("format") == _FORMAT:
        return VisionSegmenter(_vision_from_payload(payload, path), feature_dim)
    return StreamingSegmenter(model_from_payload(payload, path), feature_dim)
