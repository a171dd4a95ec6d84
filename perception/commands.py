"""``taskvet perception train|eval|stream|synth``: the command-line face of the package.

The ``taskvet`` CLI mounts :data:`group`. Every command is deterministic by ``--seed``.

* ``train``: train the causal TiFC on the synthetic benchmark (all users but the calibration
  user), fit its temperature on the calibration user, save ``state_dict`` + JSON config.
* ``eval``: leave-one-user-out evaluation, offline and online side by side; writes
  ``results.json``, reliability diagrams and confusion matrices (PNG).
* ``stream MODEL FEATURES.jsonl``: run a saved model frame by frame over
  ``{"t": s, "features": [...]}`` lines and write the supervisor's trace format
  ``{"t", "action", "alpha"}``; invalid frames are written with ``alpha: null`` and a
  ``_reason`` annotation (the supervisor ignores fields starting with ``_``).
* ``synth OUT_DIR``: write benchmark trials as feature JSON Lines (input for ``stream``).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any, TextIO

import click

from automaton.progress import progress_display
from perception._types import ACTIONS, Estimate, PerceptionError, require_torch

__all__ = ["group"]


_common = [
    click.option("--seed", default=0, show_default=True, help="Seed of data and training."),
    click.option("--users", default=6, show_default=True, help="Simulated users."),
    click.option("--trials", default=8, show_default=True, help="Trials per user."),
    click.option("--epochs", default=150, show_default=True, help="Training epochs."),
    click.option("--kernel", default=10, show_default=True, help="Temporal kernel size H."),
    click.option(
        "--kind",
        type=click.Choice(["tifc", "edtcn"]),
        default="tifc",
        show_default=True,
        help="Network: TiFC or the ED-TCN baseline.",
    ),
    click.option("--progress/--no-progress", default=True, help="Show rich progress bars."),
    click.option(
        "--data",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        help="Recorded trials (JSON Lines, e.g. from 'taskvet episodes') in place of the "
        "synthetic benchmark; --users and --trials are then ignored. With --network: a "
        "rendered vision data set (.npz, python -m verify.proxy.camera OUT.npz).",
    ),
]


def _trials(data: Path | None, seed: int, users: int, trials: int) -> tuple[Any, ...]:
    """The trials to use: the recorded file if given, else the synthetic benchmark."""
    from perception.synthetic import generate_benchmark, read_trials

    if data is not None:
        return read_trials(data)
    return generate_benchmark(seed=seed, n_users=users, trials_per_user=trials)


def _with_common(f: Any) -> Any:
    for opt in reversed(_common):
        f = opt(f)
    return f


@click.group(name="perception")
def group() -> None:
    """Action segmentation: train, evaluate and stream the TiFC network."""


_vision = [
    click.option(
        "--network",
        default=None,
        help="Vision network(s) of the ablation, comma-separated, or 'all': kClass, ResNet, "
        "sResNet, skResNet, EdSkResNet (needs --data). Without it: the kinematic --kind.",
    ),
    click.option("--frame-epochs", default=6, show_default=True,
                 help="Epochs of the per-frame vision networks (--epochs: EdSkResNet's TiFC)."),
    click.option("--subsample", default=1, show_default=True,
                 help="Each epoch of a per-frame vision network visits 1/N of the frames."),
    click.option("--lookahead", default="0", show_default=True,
                 help="EdSkResNet look-ahead(s) in seconds, comma-separated; the first one "
                 "is the trained/main one, the others are extra rows of eval."),
]


def _with_vision(f: Any) -> Any:
    for opt in reversed(_vision):
        f = opt(f)
    return f


def _vision_settings(seed: int, epochs: int, kernel: int, frame_epochs: int, lookahead: str,
                     n_boot: int, subsample: int = 1) -> Any:
    from perception._vision_experiment import VisionSettings

    try:
        las = [float(v) for v in lookahead.split(",") if v.strip()]
    except ValueError:
        raise click.BadParameter(f"{lookahead!r}: seconds, comma-separated",
                                 param_hint="--lookahead") from None
    if not las or any(v < 0 for v in las):
        raise click.BadParameter(f"{lookahead!r}: non-negative seconds",
                                 param_hint="--lookahead")
    if subsample < 1:
        raise click.BadParameter(f"{subsample}: must be >= 1", param_hint="--subsample")
    return VisionSettings(epochs=frame_epochs, subsample=subsample, tifc_epochs=epochs,
                          kernel=kernel, seed=seed,
                          lookahead_s=las[0], extra_lookaheads=tuple(las[1:]), n_boot=n_boot)


def _shifted(data: Any, seconds: float) -> Any:
    """Benchmark trials with look-ahead labels (frame t labelled with frame t + seconds)."""
    from dataclasses import replace

    from perception.vision import shift_labels

    return tuple(replace(t, labels=shift_labels(t.labels, round(seconds * t.fps))) for t in data)


def _vision_data(network: str, data: Path | None) -> tuple[list[str], Any]:
    from perception.vision import NETWORKS, load_dataset

    names = list(NETWORKS) if network == "all" else [n.strip() for n in network.split(",")]
    bad = [n for n in names if n not in NETWORKS]
    if bad:
        raise click.BadParameter(f"{bad}: use names from {list(NETWORKS)} or 'all'",
                                 param_hint="--network")
    if data is None:
        raise click.BadParameter("a vision network needs --data (a rendered data set)",
                                 param_hint="--data")
    return names, load_dataset(data)


def _eval_vision(network: str, data: Path | None, *, out_dir: Path, settings: Any,
                 progress: bool) -> None:
    from perception._vision_experiment import ablation_table, louo_vision

    names, trials = _vision_data(network, data)
    with progress_display(progress) as cb:
        report = louo_vision(trials, names, settings, cb)
    report["data"] = str(data)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n",
                                          encoding="utf-8")
    table = ablation_table(report)
    (out_dir / "table.md").write_text(table + "\n", encoding="utf-8")
    click.echo(table)
    click.echo(f"wrote {out_dir / 'results.json'} and {out_dir / 'table.md'}")


def _train_vision(network: str, data: Path | None, *, out: Path,
                  calibration_user: int | None, settings: Any, progress: bool) -> None:
    from perception import _vision_net
    from perception._vision_experiment import train_vision

    names, trials = _vision_data(network, data)
    if len(names) != 1:
        raise click.BadParameter("train takes one network", param_hint="--network")
    users = sorted({t.user for t in trials})
    cal = users[-1] if calibration_user is None else calibration_user
    with progress_display(progress) as cb:
        model = train_vision(trials, names[0], settings, cal, cb)
    _vision_net.save_vision_model(model, out)
    n = sum(p.numel() for p in model.parameters())
    click.echo(f"saved {names[0]} ({n} parameters, temperature {model.cfg.temperature:.3f}) "
               f"to {out}")


@group.command()
@_with_common
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("models/tifc.pt"),
    show_default=True,
    help="Where to save the model.",
)
@click.option(
    "--calibration-user",
    type=int,
    default=None,
    help="User whose trials fit the temperature (default: the last user).",
)
@_with_vision
def train(
    seed: int,
    users: int,
    trials: int,
    epochs: int,
    kernel: int,
    kind: str,
    progress: bool,
    data: Path | None,
    out: Path,
    calibration_user: int | None,
    network: str | None,
    frame_epochs: int,
    subsample: int,
    lookahead: str,
) -> None:
    """Train the causal network on the synthetic benchmark (or --data) and save it; with
    --network, a vision network on a rendered data set (--data, .npz)."""
    require_torch()
    if network is not None:
        _train_vision(network, data, out=out, calibration_user=calibration_user,
                      settings=_vision_settings(seed, epochs, kernel, frame_epochs, lookahead,
                                                1000, subsample), progress=progress)
        return
    from perception import _network
    from perception._experiment import Settings, train_deployable

    if data is None and users < 2:
        raise PerceptionError(f"--users {users}: need at least 2 (one trains, one calibrates)")
    trial_set = _trials(data, seed, users, trials)
    ids = sorted({t.user for t in trial_set})
    if len(ids) < 2:
        raise PerceptionError(f"{data}: trials of {len(ids)} user; need at least 2 (one "
                              f"trains, one calibrates)")
    cal = ids[-1] if calibration_user is None else calibration_user
    settings = Settings(kind=kind, epochs=epochs, kernel=kernel, seed=seed)
    with progress_display(progress) as cb:
        model = train_deployable(trial_set, settings, cal, cb)
    _network.save_model(model, out)
    click.echo(
        f"saved {kind} ({_network.count_params(model)} parameters, temperature "
        f"{model.cfg.temperature:.3f}) to {out}"
    )


def _table(report: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    keys = ["accuracy", "edit", "f1@10", "f1@25", "f1@50", "ece", "alpha_correct",
            "alpha_wrong", "auroc"]
    table = Table(title="leave-one-user-out, pooled over users")
    table.add_column("form", no_wrap=True)
    for k in keys:
        table.add_column(k.replace("alpha_", "α "), justify="right", no_wrap=True)
    for form in ("offline", "online"):
        if form in report:
            p = report[form]["pooled"]
            table.add_row(form, *(f"{p[k]:.3f}" if "alpha" in k or k == "auroc"
                                  else f"{p[k]:.2f}" for k in keys))
    Console(width=max(Console().width, 120)).print(table)


@group.command(name="eval")
@_with_common
@click.option(
    "--out-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results/perception"),
    show_default=True,
    help="Where results.json and the PNG plots go.",
)
@click.option(
    "--forms",
    default="offline,online",
    show_default=True,
    help="Comma-separated forms to evaluate: offline, online.",
)
@click.option("--n-boot", default=1000, show_default=True, help="Bootstrap resamples.")
@_with_vision
def eval_(
    seed: int,
    users: int,
    trials: int,
    epochs: int,
    kernel: int,
    kind: str,
    progress: bool,
    data: Path | None,
    out_dir: Path,
    forms: str,
    n_boot: int,
    network: str | None,
    frame_epochs: int,
    subsample: int,
    lookahead: str,
) -> None:
    """Leave-one-user-out evaluation; writes results.json and PNG plots (with --network:
    the vision ablation over a rendered data set, results.json and table.md)."""
    if network is not None:
        _eval_vision(network, data, out_dir=out_dir,
                     settings=_vision_settings(seed, epochs, kernel, frame_epochs, lookahead,
                                               n_boot, subsample), progress=progress)
        return
    from perception._experiment import Settings, louo, write_report

    chosen = tuple(f.strip() for f in forms.split(",") if f.strip())
    trial_set = _trials(data, seed, users, trials)
    ahead = _vision_settings(seed, epochs, kernel, 1, lookahead, n_boot)
    if ahead.extra_lookaheads:
        raise click.BadParameter("the kinematic network takes one look-ahead per run",
                                 param_hint="--lookahead")
    if ahead.lookahead_s > 0:
        trial_set = _shifted(trial_set, ahead.lookahead_s)
    settings = Settings(
        kind=kind, epochs=epochs, kernel=kernel, seed=seed, forms=chosen, n_boot=n_boot
    )
    with progress_display(progress) as cb:
        report, _ = louo(trial_set, settings, cb)
    report["lookahead_s"] = ahead.lookahead_s
    files = write_report(report, out_dir)
    _table(report)
    for f in files:
        click.echo(f"wrote {f}")


def _estimate_line(line: str, lineno: int, seg: Any, last_t: float | None) -> dict[str, Any]:
    try:
        raw = json.loads(line)
    except json.JSONDecodeError as exc:
        return Estimate.invalid(math.nan, f"line {lineno}: not JSON ({exc})").to_trace()
    if not isinstance(raw, dict) or "t" not in raw or "features" not in raw:
        return Estimate.invalid(
            math.nan, f"line {lineno}: expected an object with 't' and 'features'"
        ).to_trace()
    est: Estimate = seg.update(raw["features"], raw["t"])
    out = est.to_trace()
    if not est.valid:
        out["_reason"] = f"line {lineno}: {est.reason}"
    return out


def stream_file(model_path: Path, features: TextIO, out: TextIO) -> int:
    """Stream ``features`` JSON Lines through the model at ``model_path`` into ``out``.

    Returns the number of invalid samples written. Never drops a line: an unusable line
    becomes a sample with ``action`` and ``alpha`` null and a ``reason``.
    """
    from perception import load_segmenter

    seg = load_segmenter(str(model_path))
    invalid = 0
    last_t: float | None = None
    for lineno, line in enumerate(features, start=1):
        if not line.strip():
            continue
        sample = _estimate_line(line, lineno, seg, last_t)
        t = sample.get("t")
        if not isinstance(t, float) or not math.isfinite(t):
            sample["t"] = None
        if sample["alpha"] is None:
            invalid += 1
        else:
            last_t = t if isinstance(t, float) else None
        out.write(json.dumps(sample) + "\n")
    return invalid


@group.command()
@click.argument("model", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.argument("features", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "-o",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Trace file to write (default: standard output).",
)
def stream(model: Path, features: Path, out: Path | None) -> None:
    """Run MODEL over FEATURES.jsonl and write the supervisor's trace (t, action, alpha)."""
    require_torch()
    from perception import _network

    _network.set_threads(1)
    with features.open(encoding="utf-8") as src:
        if out is None:
            invalid = stream_file(model, src, sys.stdout)
        else:
            with out.open("w", encoding="utf-8") as dst:
                invalid = stream_file(model, src, dst)
    if invalid:
        click.echo(f"{invalid} invalid sample(s) written with alpha null", err=True)


@group.command()
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--seed", default=0, show_default=True, help="Seed of the benchmark.")
@click.option("--users", default=6, show_default=True, help="Simulated users.")
@click.option("--trials", default=8, show_default=True, help="Trials per user.")
def synth(out_dir: Path, seed: int, users: int, trials: int) -> None:
    """Write the synthetic benchmark as feature JSON Lines plus label files."""
    from perception.synthetic import generate_benchmark, write_features_jsonl

    out_dir.mkdir(parents=True, exist_ok=True)
    data = generate_benchmark(seed=seed, n_users=users, trials_per_user=trials)
    for tr in data:
        stem = f"user{tr.user}_trial{tr.index}"
        write_features_jsonl(tr, out_dir / f"{stem}.features.jsonl")
        (out_dir / f"{stem}.labels.json").write_text(
            json.dumps({"actions": [ACTIONS[k] for k in tr.labels], "events": tr.events}) + "\n",
            encoding="utf-8",
        )
    click.echo(f"wrote {len(data)} trials to {out_dir}")


if __name__ == "__main__":  # ``python -m perception.commands ...`` before the CLI mounts it
    group()
