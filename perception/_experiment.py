"""Leave-one-user-out training and evaluation (numpy side; torch stays in ``_network``)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from perception._config import NetworkConfig
from perception._types import ACTIONS, PerceptionError, require_torch
from perception.metrics import (
    apply_temperature,
    auroc,
    confusion_matrix,
    expected_calibration_error,
    fit_temperature,
    reliability_bins,
    segment_scores,
)
from perception.synthetic import FEATURES, Trial
from perception.vision import VisionTrial

__all__ = [
    "Settings",
    "UserResult",
    "augment_trial",
    "choose_thresholds",
    "louo",
    "pooled_scores",
    "summaries",
    "train_deployable",
    "user_result",
]

_POSITION_COLUMNS = [i for i, name in enumerate(FEATURES) if name.endswith(("_x", "_y"))]

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, slots=True)
class Settings:
    """How to train and evaluate.

    Attributes
    ----------
    kind : str
        ``"tifc"`` or ``"edtcn"``.
    epochs, lr, kernel, seed : training hyper-parameters (``kernel`` is ``H``).
    forms : tuple of str
        Which forms to evaluate: ``"online"`` (causal, stream replay) and/or ``"offline"``
        (non-causal form, whole sequence).
    n_boot : int
        Bootstrap resamples over users for the intervals.
    """

    kind: str = "tifc"
    epochs: int = 150
    lr: float = 3e-3
    kernel: int = 10
    seed: int = 0
    forms: tuple[str, ...] = ("online", "offline")
    n_boot: int = 1000

    def config(self, trials: Sequence[Trial], causal: bool) -> NetworkConfig:
        """A network config with normalisation fitted on ``trials``."""
        x = np.concatenate([t.features for t in trials]).astype(np.float64)
        filters = (32, 64, 96) if self.kind == "tifc" else (64, 96)
        return NetworkConfig(
            feature_dim=x.shape[1],
            kind=self.kind,
            kernel=self.kernel,
            filters=filters,
            causal=causal,
            feature_mean=tuple(float(v) for v in x.mean(axis=0)),
            feature_std=tuple(float(v) for v in x.std(axis=0)),
            fps=trials[0].fps,
        )


def augment_trial(
    rng: np.random.Generator, x: npt.NDArray[np.float32], y: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """Training augmentation: time stretch by 0.75-1.33 (linear for features, nearest for
    labels) and one random shift of the scene's positions (sd 0.03)."""
    f = rng.uniform(0.75, 1.33)
    n = max(8, round(len(y) * f))
    src = np.linspace(0.0, len(y) - 1, n)
    i0 = np.floor(src).astype(np.int64)
    i1 = np.minimum(i0 + 1, len(y) - 1)
    w = (src - i0)[:, None]
    xs = (1 - w) * x[i0] + w * x[i1]
    if x.shape[1] == len(FEATURES):
        xs[:, _POSITION_COLUMNS] += rng.normal(0.0, 0.03, size=len(_POSITION_COLUMNS))
    return xs.astype(np.float32), y[np.rint(src).astype(np.int64)]


def _softmax_t(logits: npt.NDArray[np.float64], temperature: float) -> npt.NDArray[np.float64]:
    return apply_temperature(logits, temperature)


@dataclass(frozen=True, slots=True)
class UserResult:
    """One test user's frames in one form."""

    user: int
    labels: tuple[npt.NDArray[np.int64], ...]
    preds: tuple[npt.NDArray[np.int64], ...]
    alpha: npt.NDArray[np.float64]
    alpha_raw: npt.NDArray[np.float64]
    correct: npt.NDArray[np.bool_]


def pooled_scores(results: Sequence[UserResult]) -> dict[str, float]:
    labels = [y for r in results for y in r.labels]
    preds = [p for r in results for p in r.preds]
    seg = segment_scores(preds, labels).as_dict()
    alpha = np.concatenate([r.alpha for r in results])
    raw = np.concatenate([r.alpha_raw for r in results])
    ok = np.concatenate([r.correct for r in results])
    out = dict(seg)
    out["ece_raw"] = 100 * expected_calibration_error(raw, ok)
    out["ece"] = 100 * expected_calibration_error(alpha, ok)
    out["alpha_correct"] = float(alpha[ok].mean()) if ok.any() else float("nan")
    out["alpha_wrong"] = float(alpha[~ok].mean()) if (~ok).any() else float("nan")
    out["alpha_gap"] = out["alpha_correct"] - out["alpha_wrong"]
    out["auroc"] = auroc(alpha, ok)
    return out


def summaries(
    results: Sequence[UserResult], n_boot: int, seed: int
) -> dict[str, Any]:
    pooled = pooled_scores(results)
    per_user = {str(r.user): pooled_scores([r]) for r in results}
    # percentile bootstrap over users: resample users with replacement, recompute pooled scores
    keys = ("accuracy", "edit", "f1@10", "f1@25", "f1@50", "ece", "alpha_gap", "auroc")
    rng = np.random.default_rng(seed)
    draws: dict[str, list[float]] = {k: [] for k in keys}
    for _ in range(n_boot):
        pick = rng.integers(0, len(results), size=len(results))
        p = pooled_scores([results[i] for i in pick])
        for k in keys:
            if np.isfinite(p[k]):
                draws[k].append(p[k])
    intervals = {
        k: [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))]
        if v
        else [float("nan"), float("nan")]
        for k, v in draws.items()
    }
    return {"pooled": pooled, "per_user": per_user, "interval95": intervals}


def _predict(
    model: Any, trials: Sequence[Trial], form: str
) -> list[npt.NDArray[np.float64]]:
    require_torch()
    from perception import _network

    fn = _network.online_logits if form == "online" else _network.offline_logits
    return [fn(model, t.features) for t in trials]


def user_result(
    user: int,
    trials: Sequence[Trial | VisionTrial],
    logits: Sequence[npt.NDArray[np.float64]],
    temp: float,
) -> UserResult:
    probs = [_softmax_t(z, temp) for z in logits]
    raw = [_softmax_t(z, 1.0) for z in logits]
    preds = tuple(p.argmax(axis=1).astype(np.int64) for p in probs)
    labels = tuple(t.labels for t in trials)
    return UserResult(
        user=user,
        labels=labels,
        preds=preds,
        alpha=np.concatenate([p.max(axis=1) for p in probs]),
        alpha_raw=np.concatenate([p.max(axis=1) for p in raw]),
        correct=np.concatenate([p == y for p, y in zip(preds, labels, strict=True)]),
    )


def louo(
    trials: Sequence[Trial], settings: Settings, progress: Progress | None = None
) -> tuple[dict[str, Any], dict[str, list[UserResult]]]:
    """Leave-one-user-out: per fold one user tests, the next user (cyclically) calibrates the
    temperature, the rest train. Returns the JSON-friendly report and the raw per-user results.
    """
    require_torch()
    from perception import _network

    users = sorted({t.user for t in trials})
    if len(users) < 3:
        raise PerceptionError(
            f"leave-one-user-out needs at least 3 users, got {len(users)}; generate more users"
        )
    bad = sorted(set(settings.forms) - {"online", "offline"})
    if bad or not settings.forms:
        raise PerceptionError(f"forms {settings.forms!r}: use 'online' and/or 'offline'")
    _network.set_threads(1)
    results: dict[str, list[UserResult]] = {f: [] for f in settings.forms}
    folds: list[dict[str, Any]] = []
    for k, test_user in enumerate(users):
        calib_user = users[(k + 1) % len(users)]
        train = [t for t in trials if t.user not in (test_user, calib_user)]
        calib = [t for t in trials if t.user == calib_user]
        test = [t for t in trials if t.user == test_user]
        fold: dict[str, Any] = {"test_user": test_user, "calibration_user": calib_user}
        for form in settings.forms:
            cfg = settings.config(train, causal=(form == "online"))
            model = _network.build_model(cfg, seed=settings.seed + k)

            def cb(epoch: int, loss: float, k: int = k, form: str = form) -> None:
                if progress is not None:
                    progress(f"fold {k + 1}/{len(users)} {form}", epoch + 1, settings.epochs)

            losses = _network.train_model(
                model,
                [(t.features, t.labels) for t in train],
                epochs=settings.epochs,
                lr=settings.lr,
                seed=settings.seed + k,
                progress=cb,
                augment=augment_trial,
            )
            cal_logits = _predict(model, calib, form)
            temp = fit_temperature(
                np.concatenate(cal_logits), np.concatenate([t.labels for t in calib])
            )
            res = user_result(test_user, test, _predict(model, test, form), temp)
            results[form].append(res)
            fold[form] = {"temperature": temp, "final_loss": losses[-1], **pooled_scores([res])}
        folds.append(fold)
    report: dict[str, Any] = {
        "settings": asdict(settings),
        "n_trials": len(trials),
        "users": users,
        "actions": list(ACTIONS),
        "folds": folds,
    }
    for form, form_res in results.items():
        report[form] = summaries(form_res, settings.n_boot, settings.seed)
        labels = np.concatenate([y for r in form_res for y in r.labels])
        preds = np.concatenate([p for r in form_res for p in r.preds])
        report[form]["confusion"] = confusion_matrix(preds, labels, len(ACTIONS)).tolist()
        conf, acc, count = reliability_bins(
            np.concatenate([r.alpha for r in form_res]),
            np.concatenate([r.correct for r in form_res]),
        )
        report[form]["reliability"] = {
            "confidence": conf.tolist(),
            "accuracy": acc.tolist(),
            "count": count.tolist(),
        }
    if "online" in results:
        report["thresholds"] = choose_thresholds(results["online"], fps=trials[0].fps)
    return report, results


def choose_thresholds(
    results: Sequence[UserResult], *, fps: float, max_wrong: float = 0.01,
    quantile: float = 0.95, t_l: float = 0.125,
) -> dict[str, Any]:
    """``T_h`` and ``M_tol`` from held-out users' online readings.

    ``T_h`` is the smallest value on a 0.01 grid (0.30 to 0.99) at which at most
    ``max_wrong`` of the readings with ``alpha >= T_h`` are wrong (so a confident reading
    is right at least 99 % of the time by default); if no value reaches it, the one with the
    fewest wrong confident readings. ``M_tol`` is the ``quantile`` of the longest stretch
    per held-out trial of consecutive readings in the band ``t_l < alpha < T_h``, in
    seconds, rounded up to a frame: the uncertainty a held-out user's trial shows at most,
    in all but 1 - ``quantile`` of the trials. The rates at the chosen values come with it.
    """
    alpha = np.concatenate([r.alpha for r in results])
    ok = np.concatenate([r.correct for r in results])
    grid = np.round(np.arange(0.30, 0.995, 0.01), 2)
    wrong_share = np.array([
        float((~ok[alpha >= g]).mean()) if (alpha >= g).any() else 1.0 for g in grid
    ])
    meets = np.flatnonzero(wrong_share <= max_wrong)
    k = int(meets[0]) if len(meets) else int(np.argmin(wrong_share))
    t_h = float(grid[k])
    longest = []
    for r in results:
        start = 0
        for y in r.labels:
            a = r.alpha[start:start + len(y)]
            start += len(y)
            band = (a > t_l) & (a < t_h)
            run = best = 0
            for b in band:
                run = run + 1 if b else 0
                best = max(best, run)
            longest.append(best)
    m_frames = int(np.ceil(np.quantile(np.asarray(longest, dtype=np.float64), quantile)))
    m_tol = round(max(1, m_frames) / fps, 6)
    confident = alpha >= t_h
    return {
        "T_h": t_h,
        "M_tol": m_tol,
        "rule": (f"T_h: smallest alpha on a 0.01 grid with at most {max_wrong:g} wrong among "
                 f"readings at or above it; M_tol: {quantile:g} quantile of the longest band "
                 f"stretch per held-out trial"),
        "wrong_among_confident": round(float(wrong_share[k]), 6),
        "confident_share_of_correct": round(float(confident[ok].mean()), 6) if ok.any() else 0.0,
        "wrong_above_T_h": round(float(confident[~ok].mean()), 6) if (~ok).any() else 0.0,
        "band_share": round(float(((alpha > t_l) & (alpha < t_h)).mean()), 6),
        "trials": len(longest),
        "longest_band_seconds": {
            "median": round(float(np.median(longest)) / fps, 6),
            "max": round(float(max(longest)) / fps, 6),
        },
    }


def write_report(report: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Write ``results.json`` and, if matplotlib is installed, the reliability diagram and
    confusion matrix of each form as PNG. Returns the files written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "results.json"]
    written[0].write_text(json.dumps(report, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return written
    for form in ("online", "offline"):
        if form not in report:
            continue
        rel = report[form]["reliability"]
        n_bins = len(rel["count"])
        fig, ax = plt.subplots(figsize=(4, 4))
        centres = (np.arange(n_bins) + 0.5) / n_bins
        mask = np.asarray(rel["count"]) > 0
        ax.bar(centres[mask], np.asarray(rel["accuracy"])[mask], width=1 / n_bins,
               edgecolor="k", alpha=0.7, label="accuracy")
        ax.plot([0, 1], [0, 1], "r--", label="perfect calibration")
        ece = report[form]["pooled"]["ece"]
        ax.set(xlabel="alpha (top softmax probability)", ylabel="frame accuracy",
               title=f"{form}: ECE {ece:.2f}% (15 bins)", xlim=(0, 1), ylim=(0, 1))
        ax.legend(loc="upper left")
        fig.tight_layout()
        path = out / f"reliability_{form}.png"
        fig.savefig(path, dpi=100, metadata={"Software": None})
        plt.close(fig)
        written.append(path)
        cm = np.asarray(report[form]["confusion"], dtype=np.float64)
        norm = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
        fig, ax = plt.subplots(figsize=(5, 4.5))
        im = ax.imshow(norm, vmin=0, vmax=1, cmap="Blues")
        ax.set_xticks(range(len(ACTIONS)), ACTIONS, rotation=45)
        ax.set_yticks(range(len(ACTIONS)), ACTIONS)
        for i in range(len(ACTIONS)):
            for j in range(len(ACTIONS)):
                if norm[i, j] >= 0.01:
                    ax.text(j, i, f"{norm[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="white" if norm[i, j] > 0.5 else "black")
        ax.set(xlabel="predicted", ylabel="true", title=f"{form}: normalised confusion")
        fig.colorbar(im, ax=ax)
        fig.tight_layout()
        path = out / f"confusion_{form}.png"
        fig.savefig(path, dpi=100, metadata={"Software": None})
        plt.close(fig)
        written.append(path)
    return written


def train_deployable(
    trials: Sequence[Trial],
    settings: Settings,
    calibration_user: int,
    progress: Progress | None = None,
) -> Any:
    """Train the causal model on every user but ``calibration_user``, fit its temperature on
    that user (online form), and return the model (temperature stored in its config)."""
    require_torch()
    from perception import _network

    users = sorted({t.user for t in trials})
    if calibration_user not in users:
        raise PerceptionError(
            f"calibration user {calibration_user} is not among the users {users}"
        )
    _network.set_threads(1)
    train = [t for t in trials if t.user != calibration_user]
    calib = [t for t in trials if t.user == calibration_user]
    cfg = settings.config(train, causal=True)
    model = _network.build_model(cfg, seed=settings.seed)

    def cb(epoch: int, loss: float) -> None:
        if progress is not None:
            progress("train", epoch + 1, settings.epochs)

    _network.train_model(
        model,
        [(t.features, t.labels) for t in train],
        epochs=settings.epochs,
        lr=settings.lr,
        seed=settings.seed,
        progress=cb,
        augment=augment_trial,
    )
    logits = _predict(model, calib, "online")
    temp = fit_temperature(np.concatenate(logits), np.concatenate([t.labels for t in calib]))
    model.cfg = cfg.with_(temperature=temp)
    return model
