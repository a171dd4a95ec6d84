"""The MPC's look-ahead confidence in the closed loop."""

from __future__ import annotations

import pytest

pytest.importorskip("pymunk")
pytest.importorskip("torch")

from perception import Estimate
from verify.proxy.lookahead import AheadSegmenter, LookaheadError, load_ahead


class _Const:
    """A segmenter that reads A01 at a fixed confidence (or nothing)."""

    feature_dim = 9

    def __init__(self, alpha: float | None) -> None:
        self.alpha, self.resets = alpha, 0

    def reset(self) -> None:
        self.resets += 1

    def update(self, features: object, t: float) -> Estimate:
        if self.alpha is None:
            return Estimate.invalid(t, "no reading")
        return Estimate(t=t, action="A01", alpha=self.alpha, probs=(), valid=True)


def test_the_speed_ramps_from_the_current_confidence_to_the_predicted_one() -> None:
    seg = AheadSegmenter(_Const(0.8), _Const(0.4), seconds=1.0)
    est = seg.update([0.0] * 9, 0.1)
    assert est.alpha == 0.8
    ahead = seg.speed_ahead(0.8, n=20, dt=0.1)
    assert ahead is not None and len(ahead) == 20
    assert ahead[0] == pytest.approx(0.8) and ahead[5] == pytest.approx(0.6)
    assert ahead[10:] == pytest.approx([0.4] * 10)
    # a speed that is a share of alpha keeps that share over the horizon
    half = seg.speed_ahead(0.4, n=20, dt=0.1)
    assert half is not None and half[10] == pytest.approx(0.2)
    # stopped, or a reading missing: the MPC holds the speed
    assert seg.speed_ahead(0.0, n=20, dt=0.1) is None
    gone = AheadSegmenter(_Const(0.8), _Const(None), seconds=1.0)
    gone.update([0.0] * 9, 0.1)
    assert gone.speed_ahead(0.8, n=20, dt=0.1) is None
    up = AheadSegmenter(_Const(0.5), _Const(1.0), seconds=0.5)
    up.update([0.0] * 9, 0.1)
    assert max(up.speed_ahead(0.9, n=20, dt=0.1) or [2.0]) == 1.0  # clipped to the bound
    seg.reset()
    assert seg.alpha_now is None and seg.now.resets == 1 and seg.ahead.resets == 1


def test_a_network_without_look_ahead_is_refused() -> None:
    with pytest.raises(LookaheadError, match="not a look-ahead network"):
        load_ahead("models/tifc.pt", "models/tifc.pt")
    with pytest.raises(LookaheadError, match="must look ahead"):
        AheadSegmenter(_Const(1.0), _Const(1.0), seconds=0.0)


def test_the_mpc_plans_with_the_predicted_confidence_in_the_loop() -> None:
    import perception
    from automaton import load
    from verify.proxy.episodes import Surgeon, run_episode

    spec = load("specs/pick_and_place.yaml")
    now = perception.load_segmenter("models/tifc.pt")
    held = run_episode(spec, Surgeon.draw(user=0), segmenter=now, max_time=30)
    ahead = run_episode(spec, Surgeon.draw(user=0), max_time=30,
                        segmenter=AheadSegmenter(now, _Const(0.05), seconds=1.0))
    pairs = list(zip(held.replay.records, ahead.replay.records, strict=False))
    first = next(i for i, (a, b) in enumerate(pairs) if a.v_cmd != b.v_cmd)
    # the supervisor read the same until the plans parted; the applied speed stayed bounded
    assert all((a.action, a.alpha) == (b.action, b.alpha) for a, b in pairs[:first])
    assert ahead.outcome.safe and ahead.outcome.speed_ok


def test_the_commands_refuse_a_network_that_does_not_look_ahead(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from tests.paths import ROOT, SPEC
    from verify.cli import entry

    model = str(ROOT / "models" / "tifc.pt")
    assert entry(["experiment", str(SPEC), "--model", model, "--runs", "1",
                  "--lookahead-model", model]) == 2
    assert "not a look-ahead network" in capsys.readouterr().err
    assert entry(["replay", str(SPEC), str(ROOT / "specs" / "traces" / "nominal.jsonl"),
                  "--lookahead-model", model]) == 2
    assert "--lookahead-model needs --model" in capsys.readouterr().err
