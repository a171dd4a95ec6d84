"""Benchmark of the perception package: streaming step latency and network size.

Run: ``.venv/bin/python bench/perception_bench.py [--out results/perception/bench.json]``

* Streaming step (``StreamingSegmenter.update``, validation included), one thread: p50/p95/max
  wall time and p95 thread-CPU time at buffer lengths from 1 frame up to the receptive field,
  plus steady state with the buffer full. On a shared machine, wall-time tails include
  preemption by other processes (the load average is recorded); CPU time does not. TiFC's
  step is incremental (one new sample per block); two baselines are measured in the same run:
  ED-TCN's window replay, and TiFC's own window replay (``TiFC.step`` on the buffered window,
  what the incremental step must equal), with the ratios reported (absolute times depend on
  the machine; ratios less so).
* Parameters and multiply-accumulates of TiFC vs ED-TCN at the same D, C and H.
* ``--vision MODEL`` (or ``--vision fresh``): the streaming step of a vision network
  (``VisionSegmenter.update`` on an :class:`Observation`: validation, motion history,
  kinematic window, backbone, and for EdSkResNet the incremental TiFC) over frames the proxy's
  camera renders, steady state, with its p95 as a ratio of the kinematic TiFC's steady p95
  measured in the same run; the bar is p95 <= 20 ms on one core (the camera runs at 10 fps).
* ``--mpc-lookahead``: the MPC's look-ahead option on the thesis's MPC scene (alpha 1.0 ->
  0.5 at step 40 -> 0.8 at step 90): held alpha against the schedule's alpha over the
  horizon (a perfect look-ahead; an upper bound of what a look-ahead segmenter can give),
  time to reach the goals and the clearance, in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from perception import NetworkConfig
from perception._network import StreamingSegmenter, build_model, count_macs, count_params
from perception.synthetic import FEATURES


def _step_times(
    seg: StreamingSegmenter, frames: np.ndarray, length: int, reps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Wall and thread-CPU time of the update that brings the buffer to ``length`` frames,
    over ``reps`` streams."""
    wall, cpu = np.empty(reps), np.empty(reps)
    for r in range(reps):
        seg.reset()
        for i in range(length - 1):
            seg.update(frames[i], float(i))
        c0, t0 = time.thread_time(), time.perf_counter()
        est = seg.update(frames[length - 1], float(length - 1))
        wall[r], cpu[r] = time.perf_counter() - t0, time.thread_time() - c0
        assert est.valid
    return wall, cpu


def _steady(seg: StreamingSegmenter, frames: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    seg.reset()
    wall, cpu = np.empty(n), np.empty(n)
    for i in range(n):
        row = frames[i % len(frames)]
        c0, t0 = time.thread_time(), time.perf_counter()
        seg.update(row, float(i))
        wall[i], cpu[i] = time.perf_counter() - t0, time.thread_time() - c0
    return wall, cpu


def _stats(times: tuple[np.ndarray, np.ndarray]) -> dict[str, float]:
    """p50/p95/max of wall time and p95 of thread CPU time (immune to preemption by other
    processes on a shared machine), in ms."""
    ms, cpu = times[0] * 1e3, times[1] * 1e3
    return {
        "p50_ms": float(np.percentile(ms, 50)),
        "p95_ms": float(np.percentile(ms, 95)),
        "max_ms": float(ms.max()),
        "cpu_p95_ms": float(np.percentile(cpu, 95)),
    }


def _vision(model: str, steps: int, tifc_steady: dict[str, float]) -> dict[str, Any]:
    """Steady-state streaming step of a vision network on rendered frames."""
    from perception._vision_net import VisionSegmenter, build_vision_model, load_vision_model
    from perception.vision import Observation, VisionConfig
    from verify.proxy.camera import render_benchmark

    if model == "fresh":
        net = build_vision_model(VisionConfig("EdSkResNet"), NetworkConfig(feature_dim=64))
    else:
        net = load_vision_model(model)
    trial = render_benchmark(seed=0, n_users=1, trials_per_user=1)[0]
    seg = VisionSegmenter(net)
    obs = [Observation(f, k) for f, k in zip(trial.frames, trial.kinematics, strict=True)]
    for i in range(50):  # warm up
        seg.update(obs[i % len(obs)], float(i))
    seg.reset()
    wall, cpu = np.empty(steps), np.empty(steps)
    for i in range(steps):
        if i % len(obs) == 0:
            seg.reset()
        c0, t0 = time.thread_time(), time.perf_counter()
        est = seg.update(obs[i % len(obs)], float(i))
        wall[i], cpu[i] = time.perf_counter() - t0, time.thread_time() - c0
        assert est.valid, est.reason
    stats = _stats((wall, cpu))
    return {
        "model": model, "network": net.cfg.network, "image_size": net.cfg.image_size,
        "widths": list(net.cfg.widths), "params": count_params(net), "steady": stats,
        "p95_ratio_over_tifc": stats["p95_ms"] / tifc_steady["p95_ms"],
        "cpu_p95_ratio_over_tifc": stats["cpu_p95_ms"] / tifc_steady["cpu_p95_ms"],
        "bar_p95_le_20ms": stats["p95_ms"] <= 20.0,
        "bar_cpu_p95_le_20ms": stats["cpu_p95_ms"] <= 20.0,
    }


class _LookAhead:
    """An MPC whose every step also gets the scenario's alpha over the horizon."""

    def __init__(self, ctrl: Any, alpha: Any) -> None:
        self.ctrl, self.alpha, self.k = ctrl, alpha, 0

    def step(self, x: Any, goals: Any, alpha: float, obstacles: Any) -> Any:
        n = self.ctrl.config.horizon
        ahead = np.array([self.alpha(self.k + j) for j in range(n)])
        self.k += 1
        return self.ctrl.step(x, goals, alpha, obstacles, alpha_ahead=ahead)


def _reach_step(states: np.ndarray, goal: np.ndarray, start: int, d: int) -> int | None:
    err = np.linalg.norm(states[start:, :, :d] - goal[None, :, :d], axis=2).max(axis=1)
    hit = np.flatnonzero(err < 1e-3)
    return int(start + hit[0]) if len(hit) else None


def _mpc_lookahead() -> dict[str, Any]:
    from mpc import MPC
    from mpc._scenario import simulate, thesis_scenario

    out: dict[str, Any] = {}
    for name in ("held", "lookahead"):
        sc = thesis_scenario(moving=True)
        ctrl = MPC(sc.config)
        t0 = time.perf_counter()
        tr = simulate(ctrl if name == "held" else _LookAhead(ctrl, sc.alpha), sc)
        d = sc.config.dim
        out[name] = {
            "reach_first_goals_step": _reach_step(tr.states[:71], sc.goals(0), 0, d),
            "reach_final_goals_step": _reach_step(tr.states, sc.goals(sc.steps - 1), 70, d),
            "clearance_between_m": tr.clearance_between,
            "speed_ratio": tr.speed_ratio,
            "all_solved": all(r.status.ok for r in tr.results),
            "wall_s": time.perf_counter() - t0,
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kernel", type=int, default=10, help="H")
    ap.add_argument("--reps", type=int, default=200, help="streams per buffer length")
    ap.add_argument("--steady", type=int, default=3000, help="steps at full buffer")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--vision", default=None,
                    help="a vision model file, or 'fresh' (untrained EdSkResNet, 96 px)")
    ap.add_argument("--vision-steps", type=int, default=600, help="vision steps timed")
    ap.add_argument("--mpc-lookahead", action="store_true",
                    help="also compare the MPC with held and predicted alpha")
    args = ap.parse_args()
    torch.set_num_threads(1)
    d = len(FEATURES)
    tifc = build_model(NetworkConfig(feature_dim=d, kernel=args.kernel))
    ed = build_model(
        NetworkConfig(feature_dim=d, kind="edtcn", filters=(64, 96), kernel=args.kernel)
    )
    frames = np.random.default_rng(0).normal(size=(4096, d)).astype(np.float32)
    rf = tifc.cfg.receptive_field
    lengths = sorted({1, 2, 4, 8, 16, 32, rf // 2, rf - 1, rf})
    result: dict[str, Any] = {
        "machine": {"python": platform.python_version(), "torch": torch.__version__,
                    "threads": torch.get_num_threads()},
        "D": d, "C": tifc.cfg.n_classes, "H": args.kernel,
        "receptive_field": rf,
    }
    seg_t, seg_e = StreamingSegmenter(tifc), StreamingSegmenter(ed)
    for seg in (seg_t, seg_e):  # warm up
        _steady(seg, frames, 200)
    per_len: dict[str, Any] = {}
    for n in lengths:
        t = _stats(_step_times(seg_t, frames, n, args.reps))
        e = _stats(_step_times(seg_e, frames, min(n, ed.cfg.receptive_field), args.reps))
        per_len[str(n)] = {"tifc": t, "edtcn": e, "p95_ratio_edtcn_over_tifc":
                           e["p95_ms"] / t["p95_ms"]}
    result["step_by_buffer_length"] = per_len
    st, se = _stats(_steady(seg_t, frames, args.steady)), _stats(_steady(seg_e, frames,
                                                                         args.steady))
    replay = StreamingSegmenter(tifc)
    replay._fast = None  # the window-replay baseline of the same network
    _steady(replay, frames, 200)
    sr = _stats(_steady(replay, frames, args.steady))
    result["steady_state"] = {"tifc": st, "edtcn": se, "tifc_window_replay": sr,
                              "p95_ratio_edtcn_over_tifc": se["p95_ms"] / st["p95_ms"],
                              "p50_ratio_replay_over_incremental": sr["p50_ms"] / st["p50_ms"],
                              "cpu_p95_ratio_replay_over_incremental":
                                  sr["cpu_p95_ms"] / st["cpu_p95_ms"]}
    worst = max(v["tifc"]["p95_ms"] for v in per_len.values())
    result["tifc_worst_p95_ms"] = max(worst, st["p95_ms"])
    worst_cpu = max(v["tifc"]["cpu_p95_ms"] for v in per_len.values())
    result["tifc_worst_cpu_p95_ms"] = max(worst_cpu, st["cpu_p95_ms"])
    result["bar_p95_le_2ms"] = result["tifc_worst_p95_ms"] <= 2.0
    result["bar_cpu_p95_le_2ms"] = result["tifc_worst_cpu_p95_ms"] <= 2.0
    result["load_average"] = list(os.getloadavg())
    length = 1000
    pt, pe = count_params(tifc), count_params(ed)
    mt, me = count_macs(tifc.cfg, length), count_macs(ed.cfg, length)
    result["size"] = {
        "tifc_params": pt, "edtcn_params": pe, "params_ratio": pe / pt,
        "tifc_macs_per_frame": mt / length, "edtcn_macs_per_frame": me / length,
        "macs_ratio": me / mt,
        "bar_params_ge_2x": pe / pt >= 2, "bar_macs_ge_5x": me / mt >= 5,
    }
    if args.vision is not None:
        result["vision"] = _vision(args.vision, args.vision_steps, st)
    if args.mpc_lookahead:
        result["mpc_lookahead"] = _mpc_lookahead()
        result["load_average"] = list(os.getloadavg())
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
