"""Closed-loop replay: the nominal trace, counterexamples from verify.check, realisability,
safety findings, determinism, the command line and its errors."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pymunk")
pytest.importorskip("casadi")

from automaton import load, read_trace
from automaton.trace import dump_samples
from tests.paths import ROOT, SPEC
from verify.check.checker import check
from verify.cli import entry
from verify.proxy.replay import Replay, ReplayError, replay

NOMINAL = ROOT / "specs" / "traces" / "nominal.jsonl"


@pytest.fixture(scope="module")
def nominal() -> Replay:
    return replay(load(SPEC), list(read_trace(NOMINAL)), seed=0)


def test_nominal_trace_delivers_the_ring_to_the_right_target(nominal: Replay) -> None:
    o = nominal.outcome
    assert o.ring_delivered and o.ring_target == "red"
    assert o.states_visited == ("I", "GTR", "G", "GTT", "R", "End")
    assert o.safe and o.speed_ok and not o.collision and o.fallbacks == 0
    assert o.min_clearance >= o.d_s and o.min_clearance_between >= o.d_s
    assert o.min_clearance_between <= o.min_clearance
    assert 0.99 < o.max_speed_ratio <= 1.0 + 1e-6  # it moves at the limit, never above
    # the trace claims the ring 0.2 s after leaving home: not tick-exact realisable
    assert not o.realisable and o.diverged_at == 6
    assert "at_goal=true" in o.divergence and "proxy gives false" in o.divergence
    assert o.held_ticks > 0
    last = nominal.records[-1]
    assert last.state == "End" and last.holder == ""
    # the arm ended home, at rest; the task time is when it got there
    assert abs(last.tip[0] - 0.0456) < 2e-3 and abs(last.tip[1] - 0.042) < 2e-3
    assert o.task_time <= last.t


def test_records_are_consistent(nominal: Replay) -> None:
    recs = nominal.records
    assert [r.t for r in recs] == sorted({r.t for r in recs})
    for r in recs:
        speed = (r.v_actual[0] ** 2 + r.v_actual[1] ** 2) ** 0.5
        assert speed <= r.limit * (1 + 1e-6) + 1e-12
        assert r.limit == pytest.approx(r.speed * nominal.config.u_max)
        if r.state in ("I", "G", "R"):
            assert r.speed == 0 and speed < 1e-12
    held = [r for r in recs if r.holder == "assistant"]
    assert held
    off = {(round(r.ring[0] - r.tip[0], 9), round(r.ring[1] - r.tip[1], 9)) for r in held}
    assert len(off) == 1  # carried at a fixed offset, never teleported
    (dx, dy), = off
    assert ((dx + 0.006) ** 2 + dy**2) ** 0.5 <= 0.003 + 1e-9  # grasped within reach
    assert {r.mpc_status for r in recs} <= {"stopped", "solved", "relaxed"}


def test_to_json_is_deterministic_and_json(nominal: Replay) -> None:
    again = replay(load(SPEC), list(read_trace(NOMINAL)), seed=0)
    a = json.dumps(nominal.to_json(steps=True), sort_keys=True)
    assert a == json.dumps(again.to_json(steps=True), sort_keys=True)
    data = json.loads(a)
    assert data["outcome"]["ring_delivered"] is True
    assert data["rates"] == {"supervisor_hz": 10.0, "mpc_hz": 10, "physics_hz": 100}
    assert "seconds" not in json.dumps(nominal.to_json())
    other = replay(load(SPEC), list(read_trace(NOMINAL)), seed=1)
    assert other.to_json(steps=True)["steps"] != data["steps"]  # the seed moves the surgeon


def _check_spec(tmp_path: Path, text: str) -> tuple[Path, Any]:
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return path, check(load(path))


def test_counterexample_of_a_seeded_bug_replays_and_is_physically_real(tmp_path: Path) -> None:
    """Grasping without at_goal: the check's counterexample is realisable, and the replay
    shows the gripper closing far from the ring (a missed grasp, nothing delivered)."""
    text = SPEC.read_text().replace(
        "to: G, when: held >= T_conf and at_goal,", "to: G, when: held >= T_conf,"
    )
    path, report = _check_spec(tmp_path, text)
    result = next(r for r in report.results if r.name == "grasp_only_at_the_ring")
    assert result.status == "fails" and result.counterexample is not None
    r = replay(load(path), list(result.counterexample.samples), seed=0)
    o = r.outcome
    assert o.realisable and o.diverged_at is None and o.divergence == ""
    spec = load(path)
    hold = math.ceil(spec.parameters["T_conf"].value / spec.period)  # ticks per held reading
    states = [s["state"] for s in result.counterexample.steps]
    assert states == ["I"] * (hold - 1) + ["GTR"] * hold + ["G"]
    assert o.states_visited == ("I", "GTR", "G")
    assert o.missed_grasps == 1 and not o.ring_delivered and o.safe


def test_witness_needing_a_teleport_is_not_realisable(tmp_path: Path) -> None:
    text = SPEC.read_text().replace(
        "properties:\n",
        "properties:\n  - {name: grasp_reachable,"
        " reachable: {target: state == G, avoiding: state == UI}}\n",
        1,
    )
    path, report = _check_spec(tmp_path, text)
    result = next(r for r in report.results if r.name == "grasp_reachable")
    assert result.counterexample is not None
    samples = list(result.counterexample.samples)
    spec = load(path)
    hold = math.ceil(spec.parameters["T_conf"].value / spec.period)
    # leave home after one held reading, claim the ring on the next one
    assert [s["at_goal"] for s in samples] == [False] * (2 * hold - 1) + [True]
    trace = tmp_path / "cex.jsonl"
    trace.write_text(dump_samples(samples))
    r = replay(spec, list(read_trace(trace)))
    last = len(samples) - 1
    assert not r.outcome.realisable and r.outcome.diverged_at == last
    assert r.outcome.divergence.startswith(
        f"tick {last} (trace line {last + 1}): the trace has at_goal=true"
    )


def test_state_divergence_without_an_at_goal_claim() -> None:
    """No at_goal in the trace (false by default): the physics reaches the ring and the
    supervisor grasps, which the trace alone never does."""
    samples = [{"t": 0.1 * (k + 1), "action": "A04" if k < 3 else "A05", "alpha": 0.95}
               for k in range(60)]
    r = replay(load(SPEC), samples)
    o = r.outcome
    assert not o.realisable and o.diverged_at is not None and o.diverged_at > 3
    assert f"tick {o.diverged_at} " in o.divergence and "enters G" in o.divergence
    assert "G" in o.states_visited


def test_an_at_goal_claim_that_changes_nothing_is_not_a_divergence() -> None:
    """In I no transition reads at_goal: the trace's at_goal=true is counted, not a
    divergence; from GTR on it matters (grasp), and there it diverges."""
    idle = [{"t": 0.1 * (k + 1), "action": "A02", "alpha": 0.9, "at_goal": True}
            for k in range(5)]
    o = replay(load(SPEC), idle).outcome
    assert o.realisable and o.at_goal_mismatches == 5
    actions = ["A04", "A04", "A05", "A05"]
    steps = [(action, round(0.6 + 0.1 * k, 1)) for k, action in enumerate(actions)]
    grasp = [*idle, *({"t": t, "action": a, "alpha": 0.95, "at_goal": True} for a, t in steps)]
    o = replay(load(SPEC), grasp).outcome
    # A04 held two ticks leaves home; the second A05 tick would grasp if at_goal were true
    assert not o.realisable and o.diverged_at == 8
    assert "would enter G, not GTR" in o.divergence


def _interception(stop: bool) -> list[dict[str, Any]]:
    """The arm goes to the ring; the surgeon's tool (scripted by `_ms`) sweeps through it.
    With ``stop`` perception fails meanwhile, so the arm stands still (ERR) and is hit."""
    samples: list[dict[str, Any]] = []
    for k in range(80):
        s: dict[str, Any] = {"t": round(0.1 * (k + 1), 1), "action": "A04", "alpha": 0.95}
        if k >= 60:
            s["alpha"] = 0.05 if stop else 0.95
            s["_ms"] = [-0.026, -0.028]
        samples.append(s)
    return samples


def test_a_stopped_arm_hit_by_the_surgeon_is_unsafe() -> None:
    r = replay(load(SPEC), _interception(stop=True))
    o = r.outcome
    assert not o.safe and o.min_clearance_between < o.d_s
    assert "ERR" in o.states_visited
    moving = replay(load(SPEC), _interception(stop=False)).outcome
    # moving, the MPC keeps its distance from the same surgeon (retracting if need be)
    assert moving.min_clearance_between >= moving.d_s - 1e-6 and moving.safe


def test_invalid_samples_replay_as_invalid_ticks() -> None:
    samples: list[Any] = list(read_trace(NOMINAL))
    samples[2] = {"t": 0.3, "action": "A03", "alpha": 1.5}
    r = replay(load(SPEC), samples)
    assert r.outcome.invalid_samples == 1
    assert r.outcome.states_visited[:2] == ("I", "ERR")
    at_line_3 = [rec for rec in r.records if rec.line == 3]
    assert at_line_3 and all(rec.state == "ERR" and rec.speed == 0 for rec in at_line_3)
    # ERR stops the task: A04 after it does not restart the arm without the surgeon's ack
    assert "GTR" not in r.outcome.states_visited and not r.outcome.ring_delivered


def test_replay_errors() -> None:
    with pytest.raises(ReplayError, match="no samples"):
        replay(load(SPEC), [])
    bad = [{"t": 0.1, "action": "A01", "alpha": 0.9, "_ms": [0.1, "x"]}]
    with pytest.raises(ReplayError, match=r"trace line 1: field '_ms'"):
        replay(load(SPEC), bad)


# ------------------------------------------------------------------ command line
def taskvet(*args: str) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("taskvet")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "verify"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_cli_nominal_exit_0_with_pictures_and_json(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = taskvet("replay", str(SPEC), str(NOMINAL), "--gif", str(out / "a.gif"), "--plot",
                  str(out / "a.svg"), "--json", str(out / "a.json"))
    assert res.returncode == 0, res.stderr
    assert "ring delivered: yes" in res.stdout and "safe:           yes" in res.stdout
    assert "realisable:     no - tick 6 (trace line 7)" in res.stdout
    assert "MPC 10 Hz, physics 100 Hz" in res.stdout
    data = json.loads((out / "a.json").read_text())
    assert data["outcome"]["safe"] is True
    assert (out / "a.gif").read_bytes()[:6] == b"GIF89a"
    assert (out / "a.svg").read_text().lstrip().startswith("<?xml")


def test_cli_names_invalid_lines_and_fields(tmp_path: Path) -> None:
    trace = tmp_path / "bad.jsonl"
    trace.write_text('{"t": 0.1, "action": "A01", "alpha": 0.9}\n'
                     '{"t": 0.2, "action": "A01", "alpah": 0.9}\nnot json\n')
    res = taskvet("replay", str(SPEC), str(trace))
    assert res.returncode == 0, res.stderr  # replayed as invalid ticks: ERR, the arm still
    assert "line 2: alpha: missing" in res.stdout and "alpah: unknown field" in res.stdout
    assert "line 3: not valid JSON" in res.stdout
    assert "states visited: I ERR" in res.stdout
    res = taskvet("replay", str(SPEC), str(trace), "--json", "-")
    assert [i["line"] for i in json.loads(res.stdout)["summary"]["invalid"]] == [2, 3]


def test_cli_exit_1_on_a_safety_violation(tmp_path: Path) -> None:
    trace = tmp_path / "hit.jsonl"
    trace.write_text(dump_samples(_interception(stop=True)))
    res = taskvet("replay", str(SPEC), str(trace), "--json", "-")
    assert res.returncode == 1, res.stderr
    assert json.loads(res.stdout)["outcome"]["safe"] is False


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.jsonl"], "cannot read the trace"),
        (["EMPTY"], "no samples"),
        (["MS"], "trace line 2: field '_ms'"),
        ([str(NOMINAL), "--plot", "x.pdf"], "expected a file ending in .png or .svg"),
        ([str(NOMINAL), "--set", "T_hh=0.7"], "T_hh"),
        ([str(NOMINAL), "--seed", "x"], "--seed"),
    ],
)
def test_cli_errors_exit_2_in_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    ms = tmp_path / "ms.jsonl"
    ms.write_text('{"t": 0.1, "action": "A01", "alpha": 0.9}\n'
                  '{"t": 0.2, "action": "A01", "alpha": 0.9, "_ms": "left"}\n')
    args = [str(empty) if a == "EMPTY" else str(ms) if a == "MS" else a for a in args]
    res = taskvet("replay", str(SPEC), *args)
    assert res.returncode == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    if "T_hh" in message:  # spec problems: the count, then one line per problem
        assert lines[0] == "1 problem in spec:" and len(lines) == 2
    else:
        assert len(lines) == 1


def test_cli_mp4_without_ffmpeg_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name: None)
    code = entry(["replay", str(SPEC), str(NOMINAL), "--mp4", str(tmp_path / "a.mp4")])
    assert code == 2
    assert "needs ffmpeg" in capsys.readouterr().err


def test_pictures_repeat_byte_for_byte(nominal: Replay, tmp_path: Path) -> None:
    from verify.proxy.pictures import write_animation, write_timeline

    digests = []
    for k in range(2):
        again = nominal if k == 0 else replay(load(SPEC), list(read_trace(NOMINAL)), seed=0)
        names = [tmp_path / f"{k}.gif", tmp_path / f"{k}.png", tmp_path / f"{k}.svg"]
        write_animation(again, names[0])
        write_timeline(again, names[1])
        write_timeline(again, names[2])
        digests.append([hashlib.sha256(n.read_bytes()).hexdigest() for n in names])
    assert digests[0] == digests[1]
    from PIL import Image

    with Image.open(tmp_path / "0.gif") as im:
        assert im.n_frames == len(nominal.records)
    with Image.open(tmp_path / "0.png") as im:
        assert im.size[0] > 500


def _surgeon_script(phases: list[tuple[str, float]]) -> list[dict[str, Any]]:
    samples: list[dict[str, Any]] = []
    for action, seconds in phases:
        for _ in range(round(seconds * 10)):
            samples.append({"t": round(0.1 * (len(samples) + 1), 1), "action": action,
                            "alpha": 0.95})
    return samples


def test_a_segmenter_replaces_the_trace_readings_and_invalid_estimates_are_invalid_ticks(
) -> None:
    from perception import ReplaySegmenter

    samples = _surgeon_script([("A01", 0.5), ("A04", 3.0)])
    script = [("A01", 0.9)] * 5 + [("A04", 0.95)] * 30
    r = replay(load(SPEC), samples, segmenter=ReplaySegmenter(script, feature_dim=9))
    assert r.records[-1].state == "GTR" and r.records[-1].alpha == 0.95
    assert r.outcome.realisable  # the readings equal the trace's, up to alpha

    class Broken(ReplaySegmenter):
        def update(self, features: Any, t: float) -> Any:
            return super().update([float("nan")] * 9 if t > 0.25 else features, t)

    r = replay(load(SPEC), samples, segmenter=Broken(script, feature_dim=9))
    assert r.outcome.invalid_samples == 0  # the trace is fine; perception is not
    assert r.records[-1].state == "ERR"
    assert not r.outcome.realisable and "enters ERR" in r.outcome.divergence


def test_the_real_network_reads_the_surgeon_from_the_proxy_kinematics() -> None:
    """models/tifc.pt on features built from the proxy: it reads what the surgeon's tool does
    (the trace's phases are longer than the motions, so it reads the next phase once a motion
    is over), and the supervisor sends the arm to the ring and grasps."""
    pytest.importorskip("torch")
    from perception import load_segmenter

    seg = load_segmenter(str(ROOT / "models" / "tifc.pt"))
    samples = _surgeon_script([("A01", 3.5), ("A02", 1.5), ("A03", 4.0), ("A04", 4.0)])
    r = replay(load(SPEC), samples, seed=0, segmenter=seg)
    reading = [s.action for s in r.records[: len(samples)]]
    assert set(reading[:20]) == {"A01"}  # reaching for the ring
    assert "A04" not in reading[:50]  # not before the surgeon carries the ring
    assert r.outcome.states_visited[:3] == ("I", "GTR", "G")


@pytest.mark.parametrize(("period", "mpc_hz"), [("0.05", 20), ("0.2", 10)])
def test_other_periods_run_the_mpc_at_a_rate_that_divides(
    tmp_path: Path, period: str, mpc_hz: int
) -> None:
    path = tmp_path / "spec.yaml"
    path.write_text(SPEC.read_text().replace("period: 0.1\n", f"period: {period}\n", 1))
    spec = load(path)
    assert str(spec.period) == {"0.05": "1/20", "0.2": "1/5"}[period]
    samples = _surgeon_script([("A04", 2.0)])
    r = replay(spec, samples)
    assert r.config.mpc_hz == mpc_hz
    assert r.to_json()["rates"]["mpc_hz"] == mpc_hz
    dt = 1.0 / mpc_hz
    times = [s.t for s in r.records]
    assert all(abs(b - a - dt) < 1e-9 for a, b in pairwise(times))
    assert "GTR" in r.outcome.states_visited and r.outcome.safe


def test_a_period_the_physics_cannot_divide_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "spec.yaml"
    path.write_text(SPEC.read_text().replace("period: 0.1\n", "period: 0.15\n", 1))
    with pytest.raises(ReplayError, match="multiple of the MPC's"):
        replay(load(path), _surgeon_script([("A04", 1.0)]))


def test_mp4_through_ffmpeg_repeats(nominal: Replay, tmp_path: Path) -> None:
    import shutil

    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed (the error path is tested above)")
    from verify.proxy.pictures import write_animation

    write_animation(nominal, tmp_path / "a.mp4")
    write_animation(nominal, tmp_path / "b.mp4")
    data = (tmp_path / "a.mp4").read_bytes()
    assert data == (tmp_path / "b.mp4").read_bytes()
    assert data[4:8] == b"ftyp"
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-show_entries", "stream=nb_read_frames",
         "-of", "csv=p=0", str(tmp_path / "a.mp4")], capture_output=True, text=True, check=False,
    )
    if probe.returncode == 0:
        assert int(probe.stdout.strip()) == len(nominal.records)


def _gif_frames(path: Path) -> list[Any]:
    from PIL import Image

    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")).astype(int))
        return out


def test_animation_has_a_legend_and_the_delivered_ring_shows_on_its_target(
    nominal: Replay, tmp_path: Path
) -> None:
    from verify.proxy.pictures import write_animation

    assert nominal.outcome.ring_delivered and nominal.outcome.ring_target == "red"
    write_animation(nominal, tmp_path / "a.gif")
    frames = _gif_frames(tmp_path / "a.gif")
    first, last = frames[0], frames[-1]
    # the legend strip under the scene: the two tools' colours and dark text
    legend = first[-70:].reshape(-1, 3)
    for rgb in ((250, 170, 70), (120, 120, 120)):
        assert (legend == rgb).all(axis=1).any(), rgb
    assert (legend < 80).all(axis=1).sum() > 300  # the labels' text
    # the ring's dark edge (25, 25, 25) borders the red target's pale fill once delivered,
    # and nowhere at the start (the ring lies away from the targets)
    red, paper = (214, 39, 40), (250, 250, 247)
    pale_red = tuple(round(0.45 * c + 0.55 * b) for c, b in zip(red, paper, strict=True))

    def edge_on_target(frame: Any) -> int:
        edge = (frame == (25, 25, 25)).all(axis=2)
        fill = (frame == pale_red).all(axis=2)
        near = np.zeros_like(fill)
        near[1:] |= fill[:-1]
        near[:-1] |= fill[1:]
        near[:, 1:] |= fill[:, :-1]
        near[:, :-1] |= fill[:, 1:]
        return int((edge & near).sum())

    assert edge_on_target(first) == 0
    assert edge_on_target(last) > 20
