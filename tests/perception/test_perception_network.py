"""TiFC and ED-TCN: shapes, causality, online == replay, save/load, sizes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from perception import (  # noqa: E402
    FeatureDimensionError,
    NetworkConfig,
    PerceptionError,
    Segmenter,
    load_segmenter,
)
from perception._network import (  # noqa: E402
    StreamingSegmenter,
    TiFC,
    build_model,
    count_macs,
    count_params,
    load_model,
    offline_logits,
    online_logits,
    save_model,
)

torch.set_num_threads(1)
D = 9


def _x(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, D)).astype(np.float32)


@pytest.fixture(scope="module")
def tifc() -> TiFC:
    m = build_model(NetworkConfig(feature_dim=D, kernel=6), seed=1)
    assert isinstance(m, TiFC)
    return m


@pytest.mark.parametrize("n", [1, 2, 7, 8, 33, 64])
def test_offline_forms_keep_the_length(n: int) -> None:
    for causal in (True, False):
        m = build_model(NetworkConfig(feature_dim=D, kernel=5, causal=causal))
        assert offline_logits(m, _x(n)).shape == (n, 8)
    e = build_model(NetworkConfig(feature_dim=D, kind="edtcn", filters=(64, 96), kernel=5))
    assert offline_logits(e, _x(n)).shape == (n, 8)


def test_online_step_equals_replay_of_the_same_window(tifc: TiFC) -> None:
    x = _x(150)
    seg = StreamingSegmenter(tifc)
    r = tifc.cfg.receptive_field
    for i in range(len(x)):
        z = seg.step_logits(x[i])
        window = x[max(0, i - r + 1) : i + 1]
        assert np.array_equal(seg.window(), window)
        replay = offline_logits(tifc, window)[-1]  # offline causal form, interpolated
        np.testing.assert_allclose(z, replay, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("kernel", [3, 10])
def test_incremental_step_equals_window_replay_after_wraps_and_reset(kernel: int) -> None:
    m = build_model(NetworkConfig(feature_dim=D, kernel=kernel), seed=kernel)
    assert isinstance(m, TiFC)
    seg = StreamingSegmenter(m)
    r = m.cfg.receptive_field
    x = _x(3 * r + 5, seed=kernel)
    for rnd in range(2):  # the second round after reset() starts from empty rings again
        for i in range(len(x)):
            z = seg.step_logits(x[i])
            window = torch.as_tensor(x[max(0, i - r + 1) : i + 1]).T[None]
            with torch.inference_mode():
                replay = m.step(window)[0].double().numpy()
            np.testing.assert_allclose(z, replay, rtol=1e-4, atol=1e-5, err_msg=f"{rnd}/{i}")
        seg.reset()
    # the stream reads the model's weights, so loading new weights changes its output
    other = build_model(m.cfg, seed=99)
    m.load_state_dict(other.state_dict())
    seg.reset()
    np.testing.assert_allclose(
        seg.step_logits(x[0]), online_logits(other, x[:1])[0], rtol=1e-4, atol=1e-5
    )


@pytest.mark.parametrize("kernel", [5, 10])
@pytest.mark.parametrize("n", [200, 203])
def test_offline_form_is_aligned_with_its_input_frames(kernel: int, n: int) -> None:
    m = build_model(NetworkConfig(feature_dim=D, kernel=kernel, causal=False), seed=3)
    assert isinstance(m, TiFC)
    # each encoded sample sits on the centre of its receptive field, at any length parity
    x = torch.zeros(1, D, n, requires_grad=True)
    h = m._encode(x)
    pos = m.sample_frames(n)
    assert len(pos) == h.shape[-1]
    checked = 0
    for j in range(h.shape[-1]):
        (g,) = torch.autograd.grad(h[0, :, j].sum(), x, retain_graph=True)
        support = np.flatnonzero(g[0].abs().sum(0).numpy() > 0)
        if support[0] > 0 and support[-1] < n - 1:  # not clipped by the sequence ends
            assert (support[0] + support[-1]) / 2 == pos[j]
            checked += 1
    assert checked >= 2
    assert np.allclose(np.diff(pos), 8.0)
    xs = _x(n, seed=4)
    out = offline_logits(m, xs)
    if kernel % 2:  # odd H: sample j is centred on frame 8 j, and frame 8 j is exactly it
        with torch.inference_mode():
            enc = m._encode(torch.as_tensor(xs).T[None])[0]
            at = m.classifier(enc.T).double().numpy()
        np.testing.assert_allclose(out[0 : n : 8], at[: len(range(0, n, 8))], atol=1e-5)
    # shifting the input by the total stride (8 frames) shifts the output by exactly 8 frames
    # away from the ends (stretching the samples over [0, T - 1] would break this)
    ext = np.concatenate([_x(8, seed=5), xs])
    shifted = offline_logits(m, ext)[8:]
    r = m.cfg.receptive_field
    np.testing.assert_allclose(shifted[r : n - r], out[r : n - r], rtol=1e-4, atol=1e-5)


def test_online_equals_every_frame_form_and_full_history(tifc: TiFC) -> None:
    x = _x(120, seed=2)
    on = online_logits(tifc, x)
    every = tifc.forward_every_frame(torch.as_tensor(x).T[None])[0].T.detach().numpy()
    np.testing.assert_allclose(on, every, rtol=1e-4, atol=1e-5)
    # the buffer is exactly the receptive field: more history changes nothing
    for i in (70, 119):
        np.testing.assert_allclose(on[i], offline_logits(tifc, x[: i + 1])[-1], atol=1e-5)


def test_causal_forms_do_not_look_ahead(tifc: TiFC) -> None:
    x = _x(80, seed=3)
    y = x.copy()
    y[50:] += 5.0
    a, b = online_logits(tifc, x), online_logits(tifc, y)
    np.testing.assert_allclose(a[:50], b[:50], atol=1e-6)
    assert not np.allclose(a[50:], b[50:])
    e = build_model(NetworkConfig(feature_dim=D, kind="edtcn", filters=(64, 96), kernel=5))
    np.testing.assert_allclose(
        offline_logits(e, x)[:48], offline_logits(e, y)[:48], atol=1e-5
    )  # pooling pairs end on the newest frame, so frames before 50 (less one pair) agree


def test_streaming_segmenter_is_a_segmenter_and_never_raises(tifc: TiFC) -> None:
    seg = StreamingSegmenter(tifc)
    assert isinstance(seg, Segmenter)
    x = _x(20, seed=4)
    ref = StreamingSegmenter(tifc)
    good = [ref.update(row, 0.1 * i) for i, row in enumerate(x)]
    out = []
    for i, row in enumerate(x):
        if i == 5:
            bad = row.copy()
            bad[2] = np.nan
            e = seg.update(bad, 0.1 * i - 0.05)
            assert not e.valid and "NaN" in e.reason
            assert not seg.update(row[:4], 0.1 * i - 0.04).valid
            assert not seg.update(row, -1.0).valid
        out.append(seg.update(row, 0.1 * i))
    assert [e.action for e in out] == [e.action for e in good]
    np.testing.assert_allclose([e.alpha for e in out], [e.alpha for e in good], rtol=1e-6)
    assert all(e.valid and 0.0 <= (e.alpha or -1) <= 1.0 for e in out)
    assert seg.buffer_length == 20
    seg.reset()
    assert seg.buffer_length == 0


def test_buffer_is_fixed_size(tifc: TiFC) -> None:
    seg = StreamingSegmenter(tifc)
    for i, row in enumerate(_x(300)):
        seg.update(row, float(i))
    assert seg.buffer_length == tifc.cfg.receptive_field
    assert seg.window().shape == (tifc.cfg.receptive_field, D)


def test_non_causal_model_cannot_stream() -> None:
    m = build_model(NetworkConfig(feature_dim=D, causal=False))
    with pytest.raises(PerceptionError, match="causal"):
        StreamingSegmenter(m)


def test_save_load_roundtrip_weights_only(tmp_path: Path, tifc: TiFC) -> None:
    path = tmp_path / "m.pt"
    tifc.cfg = tifc.cfg.with_(temperature=1.7)
    save_model(tifc, path)
    payload = torch.load(path, weights_only=True)
    assert set(payload) == {"format", "config", "state_dict"}
    assert isinstance(payload["config"], str)
    back = load_model(path)
    assert back.cfg == tifc.cfg
    x = _x(40)
    np.testing.assert_allclose(offline_logits(back, x), offline_logits(tifc, x), atol=1e-6)
    seg = load_segmenter(str(path), feature_dim=D)
    est = seg.update(x[0], 0.0)
    assert est.valid and est.action is not None
    with pytest.raises(FeatureDimensionError, match="feature_dim=4"):
        load_segmenter(str(path), feature_dim=4)


def test_bad_model_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(PerceptionError, match="does not exist"):
        load_model(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a model")
    with pytest.raises(PerceptionError, match="cannot load"):
        load_model(junk)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(PerceptionError, match="not a taskvet perception model"):
        load_model(other)


def test_wrong_input_dimension_is_a_clear_error(tifc: TiFC) -> None:
    with pytest.raises(FeatureDimensionError, match=r"\(batch, 9, time\)"):
        tifc(torch.zeros(1, 4, 10))


def test_tifc_is_smaller_than_edtcn_at_same_d_c_h() -> None:
    for h in (10, 20):
        t = build_model(NetworkConfig(feature_dim=D, kernel=h))
        e = build_model(NetworkConfig(feature_dim=D, kind="edtcn", filters=(64, 96), kernel=h))
        assert count_params(e) >= 2 * count_params(t)
        assert count_macs(e.cfg, 1000) >= 5 * count_macs(t.cfg, 1000)


def test_param_count_matches_architecture() -> None:
    t = build_model(NetworkConfig(feature_dim=D, kernel=10))
    convs = (D * 32 * 10 + 32) + (32 * 64 * 10 + 64) + (64 * 96 * 10 + 96)
    assert count_params(t) == convs + 3 + (96 * 8 + 8)  # + 3 NormPReLU slopes + classifier


def test_a_fresh_tifc_is_a_segmenter() -> None:
    m = build_model(NetworkConfig(feature_dim=D, kernel=5))
    assert isinstance(m, Segmenter)
    x = _x(30, seed=5)
    ests = [m.update(row, 0.1 * i) for i, row in enumerate(x)]
    ref = StreamingSegmenter(m)
    assert [e.alpha for e in ests] == [ref.update(row, 0.1 * i).alpha for i, row in enumerate(x)]
    m.reset()
    assert m.update(x[0], 0.0).alpha == ests[0].alpha
    off = build_model(NetworkConfig(feature_dim=D, causal=False))
    est = off.update(x[0], 0.0)  # never raises mid-stream
    assert not est.valid and "non-causal" in est.reason
