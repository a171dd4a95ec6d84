"""Leave-one-user-out ablation of the vision networks (numpy side; torch in ``_vision_net``).

Every network gets the same recipe per fold: one user tests, the next (cyclically) calibrates
the temperature, the rest train. The per-frame networks (kClass, ResNet, sResNet, skResNet)
are causal by construction (the motion history and the kinematic window only look back), so
their online and offline forms are the same computation and give the same scores.
EdSkResNet reuses the fold's skResNet as its spatial-kinematic network (the thesis trains the
two parts separately, section 5.2) and trains its TiFC on that network's features of the
training users: causal (streamed, online) and non-causal (offline).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from perception._config import NetworkConfig
from perception._experiment import UserResult, augment_trial, summaries, user_result
from perception._types import ACTIONS, PerceptionError, require_torch
from perception.metrics import fit_temperature
from perception.vision import (
    NETWORKS,
    VisionConfig,
    VisionTrial,
    enhanced_frames,
    kinematic_windows,
    shift_labels,
)

__all__ = [
    "THESIS_TABLE_5_2",
    "THESIS_TABLE_5_3",
    "VisionSettings",
    "ablation_table",
    "louo_vision",
    "train_vision",
]

#: Thesis table 5.2 (median over LOSO folds, %): accuracy, edit, F1.
THESIS_TABLE_5_2: dict[str, tuple[float, float, float]] = {
    "kClass": (77.90, 94.12, 78.68),
    "ResNet": (83.98, 76.19, 83.85),
    "sResNet": (77.90, 84.21, 77.41),
    "skResNet": (90.05, 100.00, 90.25),
    "EdSkResNet": (93.37, 100.00, 93.32),
}
#: Thesis table 5.3 (EdSkResNet with look-ahead labels, %): accuracy, edit, F1.
THESIS_TABLE_5_3: dict[float, tuple[float, float, float]] = {
    0.0: (93.37, 100.00, 93.32),
    0.5: (87.29, 88.89, 87.86),
    1.0: (85.63, 88.89, 86.22),
}

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, slots=True)
class VisionSettings:
    """The recipe shared by every network.

    Attributes
    ----------
    epochs : int
        Epochs of the per-frame networks (minibatch AdamW).
    subsample : int
        Each epoch of a per-frame network visits a random ``1/subsample`` of the frames.
    tifc_epochs : int
        Full-batch epochs of EdSkResNet's TiFC over the feature sequences.
    lr, batch, seed : training hyper-parameters.
    kernel : int
        The TiFC's temporal kernel ``H``.
    lookahead_s : float
        EdSkResNet's TiFC is trained and scored on labels this far ahead.
    extra_lookaheads : tuple of float
        :func:`louo_vision` also scores EdSkResNet at these look-aheads (seconds), reusing
        each fold's skResNet, as ``"EdSkResNet@0.5s"`` etc.
    widths, window, hidden : the network sizes (see :class:`VisionConfig`).
    n_boot : int
        Bootstrap resamples over users for the 95 % intervals.
    """

    epochs: int = 6
    subsample: int = 1
    tifc_epochs: int = 150
    lr: float = 2e-3
    batch: int = 32
    seed: int = 0
    kernel: int = 10
    lookahead_s: float = 0.0
    extra_lookaheads: tuple[float, ...] = ()
    widths: tuple[int, ...] = (16, 24, 32, 48)
    window: int = 20
    hidden: int = 64
    n_boot: int = 1000

    def config(self, network: str, train: Sequence[VisionTrial]) -> VisionConfig:
        """The network's config with the kinematic normalisation fitted on ``train``."""
        x = np.concatenate([t.kinematics for t in train]).astype(np.float64)
        return VisionConfig(
            network=network,
            image_size=int(train[0].frames.shape[1]),
            widths=self.widths,
            window=self.window,
            kinematic_dim=int(x.shape[1]),
            hidden=self.hidden,
            kinematic_mean=tuple(float(v) for v in x.mean(axis=0)),
            kinematic_std=tuple(float(v) for v in x.std(axis=0)),
            fps=train[0].fps,
            lookahead_s=self.lookahead_s if network == "EdSkResNet" else 0.0,
        )


class _Inputs:
    """Every trial's enhanced frames and kinematic windows, computed once."""

    def __init__(self, trials: Sequence[VisionTrial], window: int) -> None:
        self.trials = tuple(trials)
        self.enhanced = [enhanced_frames(t.frames, 2.0, t.fps) for t in trials]
        self.windows = [kinematic_windows(t.kinematics, window) for t in trials]

    def pick(self, users: Sequence[int]) -> list[int]:
        return [i for i, t in enumerate(self.trials) if t.user in users]

    def stacked(self, idx: Sequence[int]) -> tuple[Any, Any, Any]:
        return (np.concatenate([self.enhanced[i] for i in idx]),
                np.concatenate([self.windows[i] for i in idx]),
                np.concatenate([self.trials[i].labels for i in idx]))


def _lookahead(trial: VisionTrial, seconds: float) -> npt.NDArray[np.int64]:
    return shift_labels(trial.labels, round(seconds * trial.fps))


class _Fold:
    """One fold's training and scoring (shared by every network of the fold)."""

    def __init__(self, data: _Inputs, settings: VisionSettings, test: int, calib: int,
                 seed: int, progress: Progress | None, tag: str) -> None:
        from perception import _vision_net

        self.net = _vision_net
        self.data, self.s, self.seed, self.progress, self.tag = data, settings, seed, progress, tag
        users = sorted({t.user for t in data.trials})
        self.train = data.pick([u for u in users if u not in (test, calib)])
        self.calib, self.test = data.pick([calib]), data.pick([test])
        self.test_user = test
        self._sk: Any = None
        self._feats: dict[int, Any] | None = None

    def _cb(self, what: str, total: int) -> Callable[[int, float], None]:
        def cb(epoch: int, loss: float) -> None:
            if self.progress is not None:
                self.progress(f"{self.tag} {what}", epoch + 1, total)
        return cb

    def per_frame(self, network: str) -> Any:
        s = self.s
        cfg = s.config(network, [self.data.trials[i] for i in self.train])
        model = self.net.build_vision_model(cfg, seed=self.seed)
        enh, win, y = self.data.stacked(self.train)
        self.net.train_frames(model, enh, win, y, epochs=s.epochs, lr=s.lr, batch=s.batch,
                              seed=self.seed, subsample=s.subsample,
                              progress=self._cb(network, s.epochs))
        return model

    def logits(self, model: Any, idx: Sequence[int]) -> list[Any]:
        d = self.data
        return [self.net.frame_logits(model, d.enhanced[i], d.windows[i]) for i in idx]

    def score(self, logits_cal: list[Any], labels_cal: list[Any], logits_test: list[Any],
              tests: Sequence[VisionTrial]) -> tuple[UserResult, float]:
        temp = fit_temperature(np.concatenate(logits_cal), np.concatenate(labels_cal))
        return user_result(self.test_user, tests, logits_test, temp), temp

    def sk(self) -> Any:
        """The fold's skResNet (trained once, reused by EdSkResNet)."""
        if self._sk is None:
            self._sk = self.per_frame("skResNet")
        return self._sk

    def features(self) -> dict[int, Any]:
        """The fold's skResNet features of every trial (computed once)."""
        if self._feats is None:
            sk, d = self.sk(), self.data
            self._feats = {i: self.net.frame_features(sk, d.enhanced[i], d.windows[i])
                           for i in [*self.train, *self.calib, *self.test]}
        return self._feats

    def tifc(self, feats: Sequence[Any], labels: Sequence[Any], causal: bool) -> Any:
        from perception import _network

        x = np.concatenate(feats).astype(np.float64)
        cfg = NetworkConfig(
            feature_dim=int(x.shape[1]), kernel=self.s.kernel, causal=causal,
            feature_mean=tuple(float(v) for v in x.mean(axis=0)),
            feature_std=tuple(float(v) for v in x.std(axis=0)),
            fps=self.data.trials[0].fps,
        )
        model = _network.build_model(cfg, seed=self.seed)
        _network.train_model(
            model, list(zip(feats, labels, strict=True)), epochs=self.s.tifc_epochs,
            seed=self.seed, augment=augment_trial,
            progress=self._cb(f"EdSkResNet TiFC {'online' if causal else 'offline'}",
                              self.s.tifc_epochs),
        )
        return model


def _ed_form(fold: _Fold, feats: dict[int, Any], labels: dict[int, Any], causal: bool
             ) -> tuple[UserResult, float, Any]:
    from perception import _network

    model = fold.tifc([feats[i] for i in fold.train], [labels[i] for i in fold.train], causal)
    fn = _network.online_logits if causal else _network.offline_logits
    cal = [fn(model, feats[i]) for i in fold.calib]
    test = [fn(model, feats[i]) for i in fold.test]
    trials = [replace(fold.data.trials[i], labels=labels[i]) for i in fold.test]
    res, temp = fold.score(cal, [labels[i] for i in fold.calib], test, trials)
    return res, temp, model


def _edsk(fold: _Fold, lookahead_s: float) -> tuple[dict[str, UserResult], dict[str, float]]:
    d = fold.data
    feats = fold.features()
    labels = {i: _lookahead(d.trials[i], lookahead_s) for i in feats}
    out, temps = {}, {}
    for form, causal in (("online", True), ("offline", False)):
        out[form], temps[form], _ = _ed_form(fold, feats, labels, causal)
    return out, temps


def louo_vision(
    trials: Sequence[VisionTrial], networks: Sequence[str], settings: VisionSettings,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Leave-one-user-out over rendered trials for each of ``networks``; returns the report
    (per network and form: pooled scores, per-user scores, 95 % bootstrap intervals over
    users) with the thesis's table beside it."""
    require_torch()
    from perception import _network

    bad = [n for n in networks if n not in NETWORKS]
    if bad or not networks:
        raise PerceptionError(f"networks {bad or list(networks)}: use names from {NETWORKS}")
    users = sorted({t.user for t in trials})
    if len(users) < 3:
        raise PerceptionError(f"leave-one-user-out needs at least 3 users, got {len(users)}")
    _network.set_threads(1)
    data = _Inputs(trials, settings.window)
    rows = list(networks)
    if "EdSkResNet" in networks:
        rows += [f"EdSkResNet@{la:g}s" for la in settings.extra_lookaheads]
    results: dict[str, dict[str, list[UserResult]]] = {
        n: {"online": [], "offline": []} for n in rows}
    folds: list[dict[str, Any]] = []
    for k, test_user in enumerate(users):
        calib_user = users[(k + 1) % len(users)]
        fold = _Fold(data, settings, test_user, calib_user, settings.seed + k, progress,
                     f"fold {k + 1}/{len(users)}")
        info: dict[str, Any] = {"test_user": test_user, "calibration_user": calib_user}
        for name in rows:
            if name.startswith("EdSkResNet"):
                la = float(name.split("@")[1][:-1]) if "@" in name else settings.lookahead_s
                res, temps = _edsk(fold, la)
            else:
                model = fold.sk() if name == "skResNet" else fold.per_frame(name)
                r, t = fold.score(fold.logits(model, fold.calib),
                                  [data.trials[i].labels for i in fold.calib],
                                  fold.logits(model, fold.test),
                                  [data.trials[i] for i in fold.test])
                res, temps = {"online": r, "offline": r}, {"online": t, "offline": t}
            for form in ("online", "offline"):
                results[name][form].append(res[form])
            info[name] = {"temperature": temps}
        folds.append(info)
    report: dict[str, Any] = {
        "settings": asdict(settings),
        "networks": rows,
        "users": users,
        "n_trials": len(trials),
        "n_frames": int(sum(len(t.labels) for t in trials)),
        "actions": list(ACTIONS),
        "sources": sorted({t.source for t in trials}),
        "folds": folds,
        "results": {
            n: {f: summaries(r, settings.n_boot, settings.seed) for f, r in forms.items()}
            for n, forms in results.items()
        },
        "thesis_table_5_2": {n: dict(zip(("accuracy", "edit", "f1"), v, strict=True))
                             for n, v in THESIS_TABLE_5_2.items()},
        "thesis_table_5_3": {f"{h:g}": dict(zip(("accuracy", "edit", "f1"), v, strict=True))
                             for h, v in THESIS_TABLE_5_3.items()},
    }
    return report


def train_vision(
    trials: Sequence[VisionTrial], network: str, settings: VisionSettings,
    calibration_user: int, progress: Progress | None = None,
) -> Any:
    """The deployable network: trained on every user but ``calibration_user``, temperature
    fitted on that user's online outputs (stored in the config)."""
    require_torch()
    from perception import _network, _vision_net

    users = sorted({t.user for t in trials})
    if calibration_user not in users or len(users) < 2:
        raise PerceptionError(f"calibration user {calibration_user} is not among {users}")
    if network not in NETWORKS:
        raise PerceptionError(f"network {network!r}: use one of {NETWORKS}")
    _network.set_threads(1)
    data = _Inputs(trials, settings.window)
    fold = _Fold(data, settings, test=-1, calib=calibration_user, seed=settings.seed,
                 progress=progress, tag="train")
    if network != "EdSkResNet":
        model = fold.per_frame(network)
        cal = fold.logits(model, fold.calib)
        labels = [data.trials[i].labels for i in fold.calib]
        model.cfg = model.cfg.with_(
            temperature=fit_temperature(np.concatenate(cal), np.concatenate(labels)))
        return model
    sk = fold.sk()
    idx = [*fold.train, *fold.calib]
    feats = {i: _vision_net.frame_features(sk, data.enhanced[i], data.windows[i]) for i in idx}
    labels_d = {i: _lookahead(data.trials[i], settings.lookahead_s) for i in idx}
    tifc = fold.tifc([feats[i] for i in fold.train], [labels_d[i] for i in fold.train], True)
    cal = [_network.online_logits(tifc, feats[i]) for i in fold.calib]
    temp = fit_temperature(np.concatenate(cal), np.concatenate([labels_d[i] for i in fold.calib]))
    cfg = settings.config("EdSkResNet", [data.trials[i] for i in fold.train])
    model = _vision_net.build_vision_model(cfg.with_(temperature=temp), tifc.cfg)
    assert isinstance(model, _vision_net.EdSkResNet)
    model.sk.load_state_dict(sk.state_dict())
    model.tifc.load_state_dict(tifc.state_dict())
    return model.eval()


def _cell(summary: dict[str, Any], key: str) -> str:
    v = summary["pooled"][key]
    lo, hi = summary["interval95"].get(key, [float("nan"), float("nan")])
    return f"{v:.2f} ({lo:.1f}–{hi:.1f})"


def ablation_table(report: dict[str, Any]) -> str:
    """The report as a Markdown table: each network's accuracy, edit and F1@10 with 95 %
    intervals over users, online and offline, beside thesis table 5.2 (or 5.3)."""
    lines = [
        "| network | form | accuracy | edit | F1@10 | F1@50 | thesis acc / edit / F1 |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for name in report["networks"]:
        la = float(name.split("@")[1][:-1]) if "@" in name else None
        ref = THESIS_TABLE_5_3.get(la) if la is not None else THESIS_TABLE_5_2.get(name)
        thesis = " / ".join(f"{v:.2f}" for v in ref) if ref else "–"
        for form in ("offline", "online"):
            s = report["results"][name][form]
            lines.append(
                f"| {name} | {form} | {_cell(s, 'accuracy')} | {_cell(s, 'edit')} | "
                f"{_cell(s, 'f1@10')} | {_cell(s, 'f1@50')} | {thesis} |"
            )
    return "\n".join(lines)
