"""``taskvet risk fit``: the error model of a shipped network, from its streaming output on
users it was not trained on.

The network runs as deployed (causal, calibrated, one frame at a time) over trials of the same
simulated world it was trained in, drawn with a seed its training never used, so every user is
held out. The alpha classes are the spec's; the task model's dwell times and segment order come
from the same trials' labels.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from automaton import Spec
from verify.risk.errormodel import (
    ErrorModel,
    ErrorModelError,
    Stream,
    fit_error_model,
    fit_task_model,
)
from verify.risk.product import alpha_cuts
from verify.risk.risks import parse_risks

__all__ = ["ENDING", "HELD_OUT_SEED", "fit_from_network", "network_streams"]

HELD_OUT_SEED = 1_000_003
"""The trial generator's seed for held-out users (training uses small seeds)."""

ENDING = 4
"""Ticks at the end of a segment with perception rows of their own by default: the shipped
network reads the next action no more than four ticks before its label at 97 % of the
held-out segment boundaries (models/tifc_eval/heldout_risk.jsonl)."""


def network_streams(
    model_path: str, *, seed: int, users: int, trials: int, data: str | None = None
) -> tuple[list[Stream], dict[str, Any]]:
    """The network's reading of every frame of the recorded trials in ``data`` (JSON Lines,
    e.g. the proxy's closed-loop episodes of held-out surgeons; or, for a vision network, a
    filmed data set ``.npz`` of ``python -m verify.proxy.camera``), or of ``users`` x
    ``trials`` fresh trials of the synthetic generator."""
    import perception

    segmenter = perception.load_segmenter(model_path)
    vision = hasattr(getattr(segmenter, "cfg", None), "image_size")
    filmed = data is not None and data.endswith(".npz")
    if vision and not filmed:
        raise ErrorModelError(
            f"{model_path} is a vision network: give --data a filmed data set (.npz, "
            "python -m verify.proxy.camera OUT.npz --population experiment --model MODEL)"
        )
    actions = list(perception.ACTIONS)
    streams = []
    invalid = 0
    for trial, frames in _recorded(data, seed=seed, users=users, trials=trials, vision=vision):
        segmenter.reset()
        reads, alphas = [], []
        for k, frame in enumerate(frames):
            est = segmenter.update(frame, k / trial.fps)
            if not est.valid or est.action is None or est.alpha is None:
                invalid += 1
                reads.append(0)
                alphas.append(0.0)  # an unusable frame: read as the lowest confidence
                continue
            reads.append(actions.index(est.action))
            alphas.append(float(est.alpha))
        truth = tuple(int(x) for x in trial.labels)
        streams.append(Stream(trial.user, trial.index, truth, tuple(reads), tuple(alphas)))
    frames_n = sum(len(s.truth) for s in streams)
    provenance: dict[str, Any] = (
        {"file": data, "sha256": _digest(data), "trials": len(streams)}
        if data is not None
        else {
            "generator": "perception.synthetic.generate_benchmark",
            "seed": seed,
            "users": users,
            "trials_per_user": trials,
        }
    )
    provenance |= {
        "users_seen": sorted({s.user for s in streams}),
        "frames": frames_n,
        "invalid_frames": invalid,
        "network": "streamed causally, calibrated, one frame at a time, as deployed",
    }
    return streams, provenance


def _recorded(
    data: str | None, *, seed: int, users: int, trials: int, vision: bool
) -> Iterator[tuple[Any, Sequence[Any]]]:
    """Each recorded trial with the frames its network reads: kinematic rows, or
    ``Observation(image, kinematics)`` for a vision network over a filmed data set."""
    from perception.synthetic import generate_benchmark, read_trials
    from perception.vision import Observation, load_dataset

    if data is not None and data.endswith(".npz"):
        for vt in load_dataset(data):
            if vision:
                yield vt, [Observation(im, kin) for im, kin in
                           zip(vt.frames, vt.kinematics, strict=True)]
            else:
                yield vt, list(vt.kinematics)
        return
    recorded = (
        read_trials(data)
        if data is not None
        else generate_benchmark(seed=seed, n_users=users, trials_per_user=trials)
    )
    for trial in recorded:
        yield trial, list(trial.features)


def _digest(path: str) -> str:
    import hashlib
    from pathlib import Path

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fit_from_network(
    spec: Spec,
    model_path: str,
    *,
    seed: int = HELD_OUT_SEED,
    users: int = 6,
    trials: int = 8,
    prior: float = 1.0,
    ack: float = 0.05,
    answer: float = 0.05,
    arrival: Mapping[str, float] | None = None,
    model_digest: str = "",
    data: str | None = None,
    ending: int = ENDING,
) -> ErrorModel:
    import perception

    actions = tuple(perception.ACTIONS)
    risks = parse_risks(spec, actions)
    atoms = [a for r in risks for a in r.atoms.values()]
    cuts = alpha_cuts(spec, actions, atoms)
    streams, provenance = network_streams(
        model_path, seed=seed, users=users, trials=trials, data=data
    )
    truths = [s.truth for s in streams]
    if arrival is None:
        arrival = _arrival_from_dwell(truths, actions)
    task = fit_task_model(
        truths,
        len(actions),
        arrival=arrival,
        ack=ack,
        answer=answer,
        ending=ending,
        source=(
            "dwell times and segment order from the held-out trials' labels; arrival: the arm "
            "takes as long as the surgeon's segment that waits for it (A04 for the ring, A06 "
            f"for the target); the surgeon acknowledges ERR with per-tick probability {ack} "
            f"and answers UI with the true action with per-tick probability {answer}; the "
            "surgeon does not end an action while the supervisor waits for it"
        ),
    )
    source = {
        "model": model_path,
        "model_sha256": model_digest,
        "spec": spec.file,
        "spec_sha256": spec.sha256,
        "data": provenance,
    }
    return fit_error_model(
        streams,
        actions=actions,
        alpha_cuts=cuts,
        task=task,
        prior=prior,
        source=source,
        ending=ending,
    )


def _arrival_from_dwell(
    truths: Sequence[Sequence[int]], actions: Sequence[str]
) -> dict[str, float]:
    def mean_dwell(action: str) -> float:
        k = list(actions).index(action)
        runs, run = [], 0
        for seq in truths:
            for x in [*seq, -1]:
                if x == k:
                    run += 1
                elif run:
                    runs.append(run)
                    run = 0
        return sum(runs) / len(runs) if runs else 1.0

    return {"ring": 1.0 / mean_dwell("A04"), "target": 1.0 / mean_dwell("A06")}
