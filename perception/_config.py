"""The JSON configuration saved next to a network's state_dict (no torch here)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from perception._types import ACTIONS, PerceptionError

__all__ = ["NetworkConfig", "receptive_field"]

_KINDS = ("tifc", "edtcn")


def receptive_field(kernel: int, blocks: int = 3, stride: int = 2) -> int:
    """Receptive field of the TiFC filter, thesis eq. (3.8): ``F^l = s (F^(l-1) - 1) + H``."""
    f = 1
    for _ in range(blocks):
        f = stride * (f - 1) + kernel
    return f


@dataclass(frozen=True, slots=True)
class NetworkConfig:
    """Everything needed to rebuild a network before loading its weights.

    Attributes
    ----------
    feature_dim : int
        ``D``, features per frame.
    kind : str
        ``"tifc"`` or ``"edtcn"`` (the baseline of Lea et al. 2017).
    n_classes : int
        ``C``; the class order is :data:`perception.ACTIONS`.
    kernel : int
        ``H``, temporal kernel size.
    filters : tuple of int
        Filters per block: TiFC (32, 64, 96), ED-TCN (64, 96).
    causal : bool
        Left-padded convolutions, so the newest frame is always used (the online form).
    temperature : float
        Softmax temperature (1 until calibrated).
    feature_mean, feature_std : tuple of float
        Input normalisation, fitted on the training users.
    fps : float
        Frame rate the model was trained at.
    """

    feature_dim: int
    kind: str = "tifc"
    n_classes: int = len(ACTIONS)
    kernel: int = 10
    filters: tuple[int, ...] = (32, 64, 96)
    causal: bool = True
    temperature: float = 1.0
    feature_mean: tuple[float, ...] = field(default=())
    feature_std: tuple[float, ...] = field(default=())
    fps: float = 10.0

    def __post_init__(self) -> None:
        if not isinstance(self.feature_dim, int) or self.feature_dim < 1:
            raise PerceptionError(
                f"feature_dim={self.feature_dim!r} must be a positive int (features per frame)"
            )
        if self.kind not in _KINDS:
            raise PerceptionError(f"kind={self.kind!r} is unknown; use one of {_KINDS}")
        if self.kernel < 2:
            raise PerceptionError(f"kernel={self.kernel!r} must be >= 2")
        want = 3 if self.kind == "tifc" else 2
        if len(self.filters) != want or any(f < 1 for f in self.filters):
            raise PerceptionError(
                f"filters={self.filters!r}: {self.kind} needs {want} positive filter counts"
            )
        if not self.temperature > 0:
            raise PerceptionError(f"temperature={self.temperature!r} must be > 0")
        for name in ("feature_mean", "feature_std"):
            v = getattr(self, name)
            if v and len(v) != self.feature_dim:
                raise PerceptionError(
                    f"{name} has {len(v)} values for feature_dim={self.feature_dim}"
                )

    @property
    def receptive_field(self) -> int:
        """Frames the causal online step looks back (TiFC: eq. 3.8; ED-TCN: its window)."""
        if self.kind == "tifc":
            return receptive_field(self.kernel, len(self.filters))
        # ED-TCN: two conv+pool levels then two upsample+conv levels
        return 8 * self.kernel

    def with_(self, **changes: Any) -> NetworkConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)

    def to_json(self) -> str:
        """Serialise (sorted keys, so the same config gives the same bytes)."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> NetworkConfig:
        """Parse :meth:`to_json` output; a bad document raises :class:`PerceptionError`."""
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise PerceptionError(f"network config is not JSON ({exc}); re-save the model") from exc
        if not isinstance(raw, dict):
            raise PerceptionError(f"network config must be a JSON object, got {type(raw).__name__}")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(raw) - known)
        if unknown:
            raise PerceptionError(
                f"network config has unknown keys {unknown}; known: {sorted(known)}"
            )
        for key in ("filters", "feature_mean", "feature_std"):
            if key in raw:
                raw[key] = tuple(raw[key])
        try:
            return cls(**raw)
        except TypeError as exc:
            raise PerceptionError(f"network config is incomplete ({exc})") from exc
