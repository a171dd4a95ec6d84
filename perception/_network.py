"""TiFC and ED-TCN in torch: the only module of the package that imports torch.

Everything here takes and returns numpy arrays at its edges, so the rest of the package (the
experiment, the commands) stays importable without torch.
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
from perception._types import (
    FLOAT32_MAX,
    Estimate,
    FeatureDimensionError,
    PerceptionError,
    check_frame,
)

__all__ = [
    "EDTCN",
    "NormPReLU",
    "StreamingSegmenter",
    "TiFC",
    "build_model",
    "count_macs",
    "count_params",
    "estimate_from_logits",
    "load_model",
    "model_from_payload",
    "offline_logits",
    "online_logits",
    "read_payload",
    "save_model",
    "train_model",
    "write_payload",
]

_FORMAT = "taskvet.perception/1"
_EPS = 1e-5


class NormPReLU(nn.Module):
    """Thesis eq. (3.7): divide by the per-frame max |x| over channels, learned negative slope."""

    def __init__(self, slope: float = 0.25) -> None:
        super().__init__()
        self.slope = nn.Parameter(torch.tensor([slope]))

    def forward(self, x: Tensor) -> Tensor:
        y = x / (x.abs().amax(dim=1, keepdim=True) + _EPS)
        out: Tensor = torch.where(y >= 0, y, self.slope * y)
        return out


class _NormReLU(nn.Module):
    """ED-TCN's activation: ReLU, then divide by the per-frame max over channels."""

    def forward(self, x: Tensor) -> Tensor:
        y = F.relu(x)
        out: Tensor = y / (y.amax(dim=1, keepdim=True) + _EPS)
        return out


class _Normalise(nn.Module):
    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        d = cfg.feature_dim
        mean = torch.tensor(cfg.feature_mean or (0.0,) * d, dtype=torch.float32)
        std = torch.tensor(cfg.feature_std or (1.0,) * d, dtype=torch.float32)
        self.register_buffer("mean", mean.view(1, d, 1))
        self.register_buffer("std", std.clamp_min(1e-6).view(1, d, 1))

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.get_buffer("mean")) / self.get_buffer("std")


def _causal_pad(n: int, kernel: int) -> int:
    """Left padding for a stride-2 causal conv whose last output ends on the newest frame."""
    return kernel - 1 - ((n - 1) % 2)


class TiFC(nn.Module):
    """Time-Interpolated Fully-Convolutional network (thesis section 3.4).

    Three blocks of a stride-2 temporal convolution (kernel ``H``; 32, 64, 96 filters) each
    followed by :class:`NormPReLU`; no pooling; linear interpolation back to the input length;
    a per-frame linear layer; softmax (applied by the caller, on ``logits / temperature``).

    Forms
    -----
    * ``forward(x)``: offline form over a whole sequence ``(B, D, T) -> (B, C, T)`` logits.
      Non-causal configs pad ``(H - 1) // 2`` frames on the left of every block (the rest on
      the right), causal configs pad on the left so that each block's stride grid ends on the
      newest frame. The interpolation places each encoded sample where it belongs in the
      input (:meth:`sample_frames`: the centre of its receptive field, or for the causal form
      its newest frame), so output frame ``t`` is aligned with input frame ``t``. (Stretching
      the encoded samples over ``[0, T - 1]``, as ``align_corners=True`` does, shifts the
      output by up to 3.5 frames at the ends of a sequence.)
    * ``step(window)``: causal online form, logits of the newest frame of ``(1, D, n)``; it
      skips the interpolation (the last interpolated frame *is* the last encoded sample).
    * ``forward_every_frame(x)``: causal only; the online output at every frame at once (the
      strided stack evaluated at every shift = the same weights as dilated convolutions with
      dilations 1, 2, 4). Used for training the causal form.
    """

    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        if cfg.kind != "tifc":
            raise PerceptionError(f"TiFC needs kind='tifc', got {cfg.kind!r}")
        self.cfg = cfg
        self.norm = _Normalise(cfg)
        chans = (cfg.feature_dim, *cfg.filters)
        self.convs = nn.ModuleList(
            nn.Conv1d(chans[i], chans[i + 1], cfg.kernel, stride=2) for i in range(len(cfg.filters))
        )
        self.acts = nn.ModuleList(NormPReLU() for _ in cfg.filters)
        self.classifier = nn.Linear(cfg.filters[-1], cfg.n_classes)
        self._stream: StreamingSegmenter | None = None
        self._interp_cache: dict[tuple[int, int], tuple[Tensor, Tensor, Tensor]] = {}

    # --- the Segmenter protocol, so a fresh TiFC(config) can stand in for a loaded one ---
    @property
    def feature_dim(self) -> int:
        """Number of features per frame."""
        return self.cfg.feature_dim

    def update(self, features: npt.ArrayLike, t: float) -> Estimate:
        """One frame through the causal online step (see :class:`StreamingSegmenter`)."""
        if not self.cfg.causal:
            return Estimate.invalid(
                float(t) if isinstance(t, int | float) else math.nan,
                "this TiFC is the offline (non-causal) form and cannot stream",
            )
        if self._stream is None:
            self._stream = StreamingSegmenter(self)
        return self._stream.update(features, t)

    def reset(self) -> None:
        """Forget the streaming history."""
        if self._stream is not None:
            self._stream.reset()

    def _check(self, x: Tensor) -> None:
        if x.dim() != 3 or x.shape[1] != self.cfg.feature_dim:
            raise FeatureDimensionError(
                f"input of shape {tuple(x.shape)}; expected (batch, {self.cfg.feature_dim}, time)"
            )

    def _encode(self, x: Tensor) -> Tensor:
        h: Tensor = self.norm(x)
        k = self.cfg.kernel
        left = (k - 1) // 2
        for conv, act in zip(self.convs, self.acts, strict=True):
            n = h.shape[-1]
            if self.cfg.causal:
                h = F.pad(h, (_causal_pad(n, k), 0))
            else:
                # the same left padding at every length, so sample j of a block is always
                # centred on 2j + (k-1)/2 - left of its input, whatever the parity of n
                out = (n + 1) // 2
                h = F.pad(h, (left, 2 * (out - 1) + k - n - left))
            h = act(conv(h))
        return h

    def sample_frames(self, length: int) -> npt.NDArray[np.float64]:
        """Where the encoded samples of a ``length``-frame input sit, in input frames.

        Non-causal: sample ``j`` is centred on ``c + 2^L j`` with
        ``c = (2^L - 1) ((H - 1) / 2 - (H - 1) // 2)`` (``L`` blocks), the centre of its
        receptive field (``c = 3.5`` for an even ``H`` and three blocks: no frame is a centre).
        Causal: sample ``j`` sits on the newest frame it sees, ``length - 1 - 2^L (m - 1 - j)``.
        :meth:`forward` interpolates linearly between these positions, so its output at frame
        ``t`` is aligned with input frame ``t`` (not stretched over the sequence).

        Examples
        --------
        >>> TiFC(NetworkConfig(feature_dim=2, kernel=10, causal=False)).sample_frames(20)
        array([ 3.5, 11.5, 19.5])
        >>> TiFC(NetworkConfig(feature_dim=2, kernel=10)).sample_frames(20)
        array([ 3., 11., 19.])
        """
        blocks, k = len(self.cfg.filters), self.cfg.kernel
        m = length
        for _ in range(blocks):
            m = (m + 1) // 2
        stride = 2**blocks
        j: npt.NDArray[np.float64] = np.arange(m, dtype=np.float64)
        if self.cfg.causal:
            first = float(length - 1 - stride * (m - 1))
        else:
            first = (stride - 1) * ((k - 1) / 2 - (k - 1) // 2)
        out: npt.NDArray[np.float64] = first + stride * j
        return out

    def _interpolation(self, length: int, m: int) -> tuple[Tensor, Tensor, Tensor]:
        """Indices ``i0, i1`` and weight ``w`` of the linear interpolation to every frame."""
        key = (length, m)
        cached = self._interp_cache.get(key)
        if cached is not None:
            return cached
        pos = self.sample_frames(length)
        assert len(pos) == m
        stride = pos[1] - pos[0] if m > 1 else 1.0
        u = np.clip((np.arange(length) - pos[0]) / stride, 0.0, m - 1)
        i0 = np.minimum(np.floor(u).astype(np.int64), max(m - 2, 0))
        i1 = np.minimum(i0 + 1, m - 1)
        w = torch.as_tensor(u - i0, dtype=torch.float32)
        out = (torch.as_tensor(i0), torch.as_tensor(i1), w)
        if len(self._interp_cache) < 64:
            self._interp_cache[key] = out
        return out

    def forward(self, x: Tensor) -> Tensor:
        self._check(x)
        h = self._encode(x)
        i0, i1, w = self._interpolation(x.shape[-1], h.shape[-1])
        z = h[:, :, i0] * (1 - w) + h[:, :, i1] * w
        out: Tensor = self.classifier(z.transpose(1, 2)).transpose(1, 2)
        return out

    def step(self, window: Tensor) -> Tensor:
        if not self.cfg.causal:
            raise PerceptionError("step() needs a causal TiFC (config causal=True)")
        self._check(window)
        h = self._encode(window)
        out: Tensor = self.classifier(h[:, :, -1])
        return out

    def forward_every_frame(self, x: Tensor) -> Tensor:
        if not self.cfg.causal:
            raise PerceptionError("forward_every_frame() needs a causal TiFC")
        self._check(x)
        h = self.norm(x)
        k = self.cfg.kernel
        for i, (conv, act) in enumerate(zip(self.convs, self.acts, strict=True)):
            d = 2**i
            assert isinstance(conv, nn.Conv1d)
            h = act(F.conv1d(F.pad(h, ((k - 1) * d, 0)), conv.weight, conv.bias, dilation=d))
        out: Tensor = self.classifier(h.transpose(1, 2)).transpose(1, 2)
        return out


class EDTCN(nn.Module):
    """Encoder-Decoder TCN (Lea et al. 2017), the baseline.

    conv(H, 64) NormReLU maxpool2, conv(H, 96) NormReLU maxpool2, upsample2 conv(H, 96) NormReLU,
    upsample2 conv(H, 64) NormReLU, per-frame linear. Causal configs pad on the left only, and
    the sequence is left-padded to a multiple of 4 so the pooling pairs end on the newest frame.
    """

    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        if cfg.kind != "edtcn":
            raise PerceptionError(f"EDTCN needs kind='edtcn', got {cfg.kind!r}")
        self.cfg = cfg
        self.norm = _Normalise(cfg)
        f1, f2 = cfg.filters
        k = cfg.kernel
        self.enc1 = nn.Conv1d(cfg.feature_dim, f1, k)
        self.enc2 = nn.Conv1d(f1, f2, k)
        self.dec1 = nn.Conv1d(f2, f2, k)
        self.dec2 = nn.Conv1d(f2, f1, k)
        self.act = _NormReLU()
        self.drop = nn.Dropout(0.3)
        self.classifier = nn.Linear(f1, cfg.n_classes)

    def _pad(self, h: Tensor) -> Tensor:
        k = self.cfg.kernel
        if self.cfg.causal:
            return F.pad(h, (k - 1, 0))
        return F.pad(h, ((k - 1) // 2, k - 1 - (k - 1) // 2))

    def forward(self, x: Tensor) -> Tensor:
        if x.dim() != 3 or x.shape[1] != self.cfg.feature_dim:
            raise FeatureDimensionError(
                f"input of shape {tuple(x.shape)}; expected (batch, {self.cfg.feature_dim}, time)"
            )
        t = x.shape[-1]
        extra = (-t) % 4
        h = self.norm(x)
        h = F.pad(h, (extra, 0)) if self.cfg.causal else F.pad(h, (0, extra))
        h = F.max_pool1d(self.drop(self.act(self.enc1(self._pad(h)))), 2)
        h = F.max_pool1d(self.drop(self.act(self.enc2(self._pad(h)))), 2)
        h = self.drop(self.act(self.dec1(self._pad(F.interpolate(h, scale_factor=2.0)))))
        h = self.drop(self.act(self.dec2(self._pad(F.interpolate(h, scale_factor=2.0)))))
        h = h[:, :, extra:] if self.cfg.causal else h[:, :, :t]
        out: Tensor = self.classifier(h.transpose(1, 2)).transpose(1, 2)
        return out

    def step(self, window: Tensor) -> Tensor:
        """Online form by window replay: logits of the newest frame of ``(1, D, n)``."""
        out: Tensor = self.forward(window)[:, :, -1]
        return out


Model = TiFC | EDTCN
Augment = Callable[
    [np.random.Generator, npt.NDArray[np.float32], npt.NDArray[np.int64]],
    tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]],
]


def build_model(cfg: NetworkConfig, seed: int = 0) -> Model:
    """A freshly initialised network for ``cfg`` (deterministic by ``seed``)."""
    torch.manual_seed(seed)
    return TiFC(cfg) if cfg.kind == "tifc" else EDTCN(cfg)


def count_params(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def count_macs(cfg: NetworkConfig, length: int) -> int:
    """Multiply-accumulates of the offline form over ``length`` frames (convs, classifier and,
    for TiFC, 2 per interpolated value; normalisation and activations not counted)."""
    k, d, c = cfg.kernel, cfg.feature_dim, cfg.n_classes
    if cfg.kind == "tifc":
        macs, n, cin = 0, length, d
        for f in cfg.filters:
            n = (n + 1) // 2
            macs += n * f * cin * k
            cin = f
        return macs + 2 * length * cin + length * cin * c
    f1, f2 = cfg.filters
    t = length + (-length) % 4
    return (
        t * f1 * d * k
        + (t // 2) * f2 * f1 * k
        + (t // 2) * f2 * f2 * k
        + t * f1 * f2 * k
        + length * f1 * c
    )


def _to_tensor(x: npt.ArrayLike) -> Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float32)).T.unsqueeze(0).contiguous()


def offline_logits(model: Model, features: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Offline form over a whole ``(T, D)`` sequence -> ``(T, C)`` logits (no temperature)."""
    model.eval()
    with torch.inference_mode():
        out = model(_to_tensor(features))[0].T
    result: npt.NDArray[np.float64] = out.double().numpy()
    return result


def online_logits(model: Model, features: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Stream replay: feed ``(T, D)`` frames one by one through :class:`StreamingSegmenter`
    and collect the raw logits of each step -> ``(T, C)``."""
    seg = StreamingSegmenter(model)
    x = np.asarray(features, dtype=np.float32)
    out = np.empty((len(x), model.cfg.n_classes))
    for i, row in enumerate(x):
        out[i] = seg.step_logits(row)
    return out


def train_model(
    model: Model,
    sequences: Sequence[tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]],
    epochs: int = 150,
    lr: float = 3e-3,
    seed: int = 0,
    progress: Callable[[int, float], None] | None = None,
    augment: Augment | None = None,
    weight_decay: float = 1e-4,
) -> list[float]:
    """AdamW (cosine schedule) on the per-frame cross-entropy; returns the loss per epoch.

    A causal TiFC trains its online output at every frame (:meth:`TiFC.forward_every_frame`);
    other models train their offline form. Either way all sequences go in one batch, padded on
    the right by repeating the last frame, with the padding masked out of the loss.
    ``augment(rng, x, y) -> (x, y)`` is applied to every sequence every epoch (e.g. time
    stretching); it must keep ``len(x) == len(y)``.
    """
    torch.manual_seed(seed)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(epochs, 1))
    losses: list[float] = []
    rng = np.random.default_rng(seed)
    every_frame = isinstance(model, TiFC) and model.cfg.causal

    def batch() -> tuple[Tensor, Tensor]:
        seqs = [augment(rng, x, y) if augment else (x, y) for x, y in sequences]
        tmax = max(len(y) for _, y in seqs)
        xb = torch.zeros(len(seqs), model.cfg.feature_dim, tmax)
        yb = torch.full((len(seqs), tmax), -100, dtype=torch.long)
        for i, (x, y) in enumerate(seqs):
            xt = torch.as_tensor(np.asarray(x, dtype=np.float32)).T
            xb[i, :, : len(y)] = xt
            xb[i, :, len(y) :] = xt[:, -1:]  # edge padding, masked out of the loss
            yb[i, : len(y)] = torch.as_tensor(np.asarray(y, dtype=np.int64))
        return xb, yb

    for epoch in range(epochs):
        model.train()
        opt.zero_grad()
        xb, yb = batch()
        if every_frame:
            assert isinstance(model, TiFC)
            logits = model.forward_every_frame(xb)
        else:
            logits = model(xb)
        loss = F.cross_entropy(logits, yb, ignore_index=-100)
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        sched.step()
        total = float(loss.detach())
        losses.append(total)
        if progress is not None:
            progress(epoch, total)
    model.eval()
    return losses


class _TiFCStream:
    """The causal TiFC step computed incrementally: one new sample per block per frame.

    The causal grid of every block ends on the newest frame, so the block-``l`` sample of frame
    ``t`` reads the block-``(l-1)`` samples of frames ``t, t - d, ..., t - d (H - 1)`` with
    ``d = 2^(l-1)`` (the dilated view of :meth:`TiFC.forward_every_frame`). Each block keeps the
    last ``d (H - 1) + 1`` samples of its input in a fixed-size ring (zeros before the stream
    starts, as the replay's zero padding), so a step costs one output per block instead of a
    replay of the whole window. The weights are read through views of the model's parameters.
    """

    def __init__(self, model: TiFC) -> None:
        k = model.cfg.kernel
        with torch.no_grad():
            self._mean = model.norm.get_buffer("mean").view(-1)
            self._std = model.norm.get_buffer("std").view(-1)
            self._blocks: list[tuple[Tensor, Tensor, Tensor, int, int]] = []
            for i, (conv, act) in enumerate(zip(model.convs, model.acts, strict=True)):
                assert isinstance(conv, nn.Conv1d) and isinstance(act, NormPReLU)
                assert conv.bias is not None
                d = 2**i
                self._blocks.append(
                    (conv.weight.reshape(conv.out_channels, -1), conv.bias, act.slope, d,
                     d * (k - 1) + 1)
                )
            self._cls_w = model.classifier.weight
            self._cls_b = model.classifier.bias
        # ring of span S stored twice ((C, 2S)), so the last S samples are one slice
        self._rings = [torch.zeros(w.shape[1] // k, 2 * span) for w, _, _, _, span in self._blocks]
        self._pos = [0] * len(self._blocks)

    def reset(self) -> None:
        for ring in self._rings:
            ring.zero_()
        self._pos = [0] * len(self._blocks)

    def step(self, frame: npt.NDArray[np.float32]) -> Tensor:
        with torch.inference_mode():
            h = (torch.from_numpy(frame) - self._mean) / self._std
            for i, (w, b, slope, d, span) in enumerate(self._blocks):
                ring, p = self._rings[i], (self._pos[i] + 1) % span
                self._pos[i] = p
                ring.select(1, p).copy_(h)
                ring.select(1, p + span).copy_(h)
                z = torch.addmv(b, w, ring[:, p + 1 : p + 1 + span : d].reshape(-1))
                z.div_(z.abs().max().add_(_EPS))  # NormPReLU, in place: max |x|, then slope
                h = F.prelu(z, slope)
            out: Tensor = torch.addmv(self._cls_b, self._cls_w, h)
        return out


class StreamingSegmenter:
    """The causal online form behind the :class:`perception.Segmenter` protocol.

    Frames go into a fixed-size circular buffer of ``receptive_field`` frames; each
    :meth:`update` runs the online step on the buffer only, so its cost does not grow with the
    stream. A bad frame (wrong shape, NaN/inf, time not increasing) gives an invalid
    :class:`Estimate` and leaves the buffer untouched; nothing raises mid-stream.

    For a TiFC the step is computed incrementally (one new sample per block, rings of the
    blocks' recent outputs; equal to :meth:`TiFC.step` on :meth:`window` to float tolerance);
    an ED-TCN replays the window.
    """

    def __init__(self, model: Model, feature_dim: int | None = None) -> None:
        if feature_dim is not None and feature_dim != model.cfg.feature_dim:
            raise FeatureDimensionError(
                f"feature_dim={feature_dim} but the model takes {model.cfg.feature_dim} "
                "features per frame; use a model trained on your features"
            )
        if not model.cfg.causal:
            raise PerceptionError(
                "streaming needs a causal model; train with the causal form (config causal=True)"
            )
        self.model = model.eval()
        self.cfg = model.cfg
        self._n = self.cfg.receptive_field
        self._buf = np.zeros((self._n, self.cfg.feature_dim), dtype=np.float32)
        self._count = 0
        self._last_t: float | None = None
        self._fast = _TiFCStream(model) if isinstance(model, TiFC) else None
        self._norm = _norm_arrays(model)
        self._safe = _no_overflow_below(self._norm)

    @property
    def feature_dim(self) -> int:
        """Number of features per frame."""
        return self.cfg.feature_dim

    @property
    def buffer_length(self) -> int:
        """Frames currently held (at most the receptive field)."""
        return min(self._count, self._n)

    def reset(self) -> None:
        """Forget the history."""
        self._buf[:] = 0.0
        self._count = 0
        self._last_t = None
        if self._fast is not None:
            self._fast.reset()

    def window(self) -> npt.NDArray[np.float32]:
        """The buffered frames in time order, ``(buffer_length, D)``."""
        m = self.buffer_length
        head = self._count % self._n
        if self._count <= self._n:
            return self._buf[:m].copy()
        return np.concatenate([self._buf[head:], self._buf[:head]])

    def step_logits(self, frame: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        """Push one already-validated ``(D,)`` frame and return the newest frame's raw logits."""
        self._buf[self._count % self._n] = frame
        self._count += 1
        if self._fast is not None:
            return self._fast.step(frame).double().numpy()
        win = torch.from_numpy(self.window().T.copy()).unsqueeze(0)
        with torch.inference_mode():
            out = self.model.step(win)[0]
        return out.double().numpy()

    def _overflow(self, frame: npt.NDArray[np.float32]) -> str:
        """Why ``frame`` overflows float32 once normalised ("" when it does not)."""
        if self._norm is None:
            return ""
        if float(np.abs(frame).max(initial=0.0)) <= self._safe:  # the common case
            return ""
        mean, std = self._norm
        with np.errstate(over="ignore", invalid="ignore"):
            finite = np.isfinite((frame - mean) / std)
        if finite.all():
            return ""
        bad = np.flatnonzero(~finite).tolist()
        return f"features overflow float32 once normalised at indices {bad}"

    def update(self, features: npt.ArrayLike, t: float) -> Estimate:
        """Consume one frame at time ``t``; never raises on a bad frame."""
        frame, reason = check_frame(features, t, self.cfg.feature_dim, self._last_t)
        if frame is None:
            try:
                tf = float(t)
            except (TypeError, ValueError):
                tf = float("nan")
            return Estimate.invalid(tf, reason)
        reason = self._overflow(frame)
        if reason:  # checked before the frame enters the ring buffers
            return Estimate.invalid(float(t), reason)
        try:
            z = self.step_logits(frame) / self.cfg.temperature
        except Exception as exc:  # a failing step must not stop the stream
            return Estimate.invalid(float(t), f"network step failed: {exc}")
        self._last_t = float(t)
        if not np.all(np.isfinite(z)):
            # the overflow is in the history now: drop it, so later frames are not poisoned
            self.reset()
            self._last_t = float(t)
            return Estimate.invalid(float(t), "network output not finite; history cleared")
        return estimate_from_logits(float(t), z)


def _norm_arrays(model: Model) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]] | None:
    """The model's input mean and std as ``(D,)`` arrays sharing the buffers' memory (None
    for a model without input normalisation)."""
    norm = getattr(model, "norm", None)
    if norm is None:
        return None
    return (norm.get_buffer("mean").view(-1).numpy(), norm.get_buffer("std").view(-1).numpy())


def _no_overflow_below(norm: tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]] | None
                       ) -> float:
    """A bound on ``|frame|`` below which normalising cannot overflow float32 (half the exact
    bound, a margin for rounding); 0 when there is none."""
    if norm is None or norm[0].size == 0:
        return 0.0
    mean, std = norm
    room = min(FLOAT32_MAX, FLOAT32_MAX * float(std.min())) - float(np.abs(mean).max())
    return max(0.0, 0.5 * room)


def estimate_from_logits(t: float, logits: npt.NDArray[np.float64]) -> Estimate:
    """The estimate of already temperature-scaled logits (a stable softmax)."""
    z = logits - logits.max()
    p = np.exp(z)
    return Estimate.from_probs(t, p / p.sum())


def write_payload(payload: dict[str, Any], path: str | Path) -> None:
    """``torch.save`` a model file's dict (plain values and tensors: no pickled objects)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, p)


def read_payload(path: str | Path) -> dict[str, Any]:
    """A model file's dict, read with ``torch.load(weights_only=True)``; a missing or
    unreadable file raises :class:`PerceptionError`."""
    p = Path(path)
    if not p.is_file():
        raise PerceptionError(f"model file {str(p)!r} does not exist; train one first")
    try:
        payload: Any = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise PerceptionError(
            f"cannot load model {str(p)!r}: not a file torch.load(weights_only=True) can read "
            f"({type(exc).__name__}: {exc}); save models with perception.save_model"
        ) from exc
    if not isinstance(payload, dict):
        raise PerceptionError(f"{str(p)!r} is not a taskvet perception model")
    return payload


def save_model(model: Model, path: str | Path) -> None:
    """Save ``{"format", "config" (JSON text), "state_dict"}``: no pickled objects."""
    write_payload({
        "format": _FORMAT,
        "config": model.cfg.to_json(),
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
    }, path)


def load_model(path: str | Path) -> Model:
    """Load a model saved by :func:`save_model` with ``torch.load(weights_only=True)``."""
    return model_from_payload(read_payload(path), path)


def model_from_payload(payload: dict[str, Any], path: str | Path) -> Model:
    """The network of a :func:`read_payload` dict written by :func:`save_model`."""
    p = Path(path)
    if payload.get("format") != _FORMAT:
        raise PerceptionError(f"{str(p)!r} is not a taskvet perception model (format {_FORMAT})")
    cfg = NetworkConfig.from_json(str(payload["config"]))
    model = build_model(cfg)
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise PerceptionError(f"weights in {str(p)!r} do not fit its config ({exc})") from exc
    return model.eval()


def set_threads(n: int = 1) -> None:
    """Limit torch to ``n`` threads (the online path runs single-threaded)."""
    torch.set_num_threads(n)
