"""The proxy's camera: deterministic frames that show the scene, with per-seed variation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymunk")

from perception.synthetic import generate_benchmark
from verify.proxy.camera import (
    Camera,
    CameraStyle,
    SceneSnapshot,
    render_trial,
    snapshot,
    snapshot_from_features,
)
from verify.proxy.scene import Layout, PickAndPlace


def _pixel(cam: Camera, p: tuple[float, float]) -> tuple[int, int]:
    """Row and column of plane point ``p`` for an ideal camera centred on the origin."""
    col = int((p[0] / cam.view + 0.5) * cam.size)
    row = int((0.5 - p[1] / cam.view) * cam.size)
    return row, col


def test_same_seed_same_bytes_and_other_seed_differs() -> None:
    snap = snapshot(PickAndPlace())
    a = [Camera(seed=5).render(snap) for _ in range(2)]
    cam = Camera(seed=5)
    stream = [cam.render(snap).tobytes() for _ in range(3)]
    cam.reset()
    assert [cam.render(snap).tobytes() for _ in range(3)] == stream
    assert a[0].tobytes() == a[1].tobytes()
    assert Camera(seed=6).render(snap).tobytes() != a[0].tobytes()
    assert a[0].shape == (96, 96, 3) and a[0].dtype == np.uint8


def test_styles_vary_by_seed_within_their_ranges() -> None:
    styles = [Camera(seed=s).style for s in range(20)]
    gains = [s.gain for s in styles]
    assert 0.75 <= min(gains) < max(gains) <= 1.2
    assert len({round(s.blur_px, 6) for s in styles}) == 20
    assert all(2 <= len(s.spots) <= 4 for s in styles)
    assert all(abs(s.rotation) <= np.radians(3) for s in styles)


def test_ideal_camera_draws_ring_targets_and_tools_where_they_are() -> None:
    world = PickAndPlace()
    cam = Camera(style=CameraStyle(noise=0.0))
    img = cam.render(snapshot(world)).astype(int)
    lay = world.layout
    # ring: a red annulus, its rim red, its centre tissue
    r, c = _pixel(cam, (lay.ring[0] + lay.ring_radius, lay.ring[1]))
    assert img[r, c, 0] > 150 and img[r, c, 1] < 80
    for name, pos in lay.targets:
        r, c = _pixel(cam, pos)
        channel = {"red": 0, "green": 1, "blue": 2}[name]
        assert img[r, c, channel] == img[r, c].max(), name
    # the assistant's shaft: grey (channels nearly equal) midway between tip and trocar
    tip = world.scene.tip_xy(world.AS)
    tro = lay.assist_trocar
    mid = (tip[0] + 0.2 * (tro[0] - tip[0]), tip[1] + 0.2 * (tro[1] - tip[1]))
    r, c = _pixel(cam, mid)
    assert np.ptp(img[r, c]) < 30 and img[r, c].min() > 100  # tissue: ptp > 80


def test_a_tool_over_the_ring_hides_it_and_tissue_hides_an_invisible_ring() -> None:
    lay = Layout()
    cam = Camera(style=CameraStyle(noise=0.0))
    rim = (lay.ring[0] + lay.ring_radius, lay.ring[1])
    base = dict(as_trocar=lay.assist_trocar, as_tip=lay.assist_home, as_jaw=1.0,
                ms_trocar=lay.surgeon_trocar, ms_jaw=1.0, ring=lay.ring, ring_held=False)
    free = SceneSnapshot(ms_tip=lay.surgeon_start, **base)  # type: ignore[arg-type]
    over = SceneSnapshot(ms_tip=(rim[0], rim[1] - 0.004), **base)  # type: ignore[arg-type]
    hidden = SceneSnapshot(ms_tip=lay.surgeon_start, ring_visible=False,  # type: ignore[arg-type]
                           **base)
    r, c = _pixel(cam, rim)
    red = [cam.render(s)[r, c].astype(int) for s in (free, over, hidden)]
    assert red[0][0] - red[0][1] > 100  # the ring's red
    assert red[1][0] - red[1][1] < 40  # the surgeon's shaft covers the rim
    assert red[2][0] - red[2][1] < red[0][0] - red[0][1] - 60  # under the tissue flap


def test_jaws_open_and_close() -> None:
    lay = Layout()
    cam = Camera(style=CameraStyle(noise=0.0))
    common = dict(as_trocar=lay.assist_trocar, as_tip=lay.assist_home, ms_trocar=lay.surgeon_trocar,
                  ms_tip=(0.0, -0.01), ms_jaw=1.0, ring=lay.ring, ring_held=False)
    opened = cam.render(SceneSnapshot(as_jaw=1.0, **common))  # type: ignore[arg-type]
    closed = cam.render(SceneSnapshot(as_jaw=0.0, **common))  # type: ignore[arg-type]
    assert np.abs(opened.astype(int) - closed.astype(int)).sum() > 500


def test_rendered_trial_keeps_the_trials_labels_and_kinematics() -> None:
    trial = generate_benchmark(seed=1, n_users=1, trials_per_user=1)[0]
    vt = render_trial(trial, camera_seed=3, size=32, source="test")
    assert vt.frames.shape == (len(trial.labels), 32, 32, 3)
    assert np.array_equal(vt.labels, trial.labels)
    assert np.array_equal(vt.kinematics, trial.features)
    assert "camera seed [3, 0, 0]" in vt.source
    again = render_trial(trial, camera_seed=3, size=32, source="test")
    assert again.frames.tobytes() == vt.frames.tobytes()


def test_snapshot_from_features_maps_the_unit_square_to_the_plane() -> None:
    lay = Layout()
    f = [0.5, 0.5, 1.0, 0.75, 0.25, 0.0, 0.5, 0.5, 0.0]
    snap = snapshot_from_features(f, target=(0.75, 0.25))
    assert snap.ms_tip == (0.0, 0.0)
    assert snap.as_tip == pytest.approx((0.25 * lay.scale, -0.25 * lay.scale))
    assert snap.as_jaw == 0.0 and snap.ms_jaw == 1.0 and not snap.ring_visible
    assert dict(snap.targets)[lay.ring_colour] == pytest.approx(snap.as_tip)


def test_a_closed_loop_episode_is_filmed_with_its_labels() -> None:
    from automaton import load
    from perception import ACTIONS
    from verify.proxy.camera import render_episode
    from verify.proxy.episodes import Surgeon, run_episode

    ep = run_episode(load("specs/pick_and_place.yaml"), Surgeon.draw(user=0))
    vt = render_episode(ep, camera_seed=2, user=0, index=0, size=32, source="episode")
    assert len(vt.frames) == len(ep.ticks) and vt.fps == pytest.approx(10.0)
    assert [ACTIONS[k] for k in vt.labels] == [tk.label for tk in ep.ticks]
    assert np.allclose(vt.kinematics, np.asarray([tk.features for tk in ep.ticks]), atol=1e-6)
    assert vt.source == "episode; camera seed [2, 0, 0], 32 px"
    # the frames follow the scene: the surgeon's tool moves, so consecutive frames differ
    assert np.abs(np.diff(vt.frames.astype(int), axis=0)).sum(axis=(1, 2, 3)).max() > 1000


def test_the_data_set_of_a_further_round_has_the_network_in_the_loop(tmp_path: Path) -> None:
    from perception.vision import load_dataset
    from verify.proxy.camera import main
    from verify.proxy.episodes import Surgeon, run_episode, stall_cut

    pytest.importorskip("torch")
    base, out = tmp_path / "r0.npz", tmp_path / "agg.npz"
    common = ["--users", "1", "--trials", "1", "--size", "32", "--max-time", "4"]
    assert main([str(base), *common]) == 0
    assert main([str(out), *common, "--first-trial", "2", "--model", "models/tifc.pt",
                 "--max-stall", "1.0", "--set", "T_h=0.93", "--after", str(base)]) == 0
    first, new = load_dataset(out)
    assert first.source == load_dataset(base)[0].source and "script in the loop" in first.source
    assert (new.user, new.index) == (0, 2) and "models/tifc.pt in the loop" in new.source
    assert "T_h=0.93" in new.source
    # the same episode, run here with the network: the file holds it up to its stall cut
    import perception
    from automaton import load

    spec = load("specs/pick_and_place.yaml", {"T_h": "0.93"})
    ep = run_episode(spec, Surgeon.draw(user=0, trial=2),
                     segmenter=perception.load_segmenter("models/tifc.pt"), max_time=4.0)
    labels = [tk.label for tk in ep.ticks]
    keep = stall_cut(labels, 10)
    assert [perception.ACTIONS[k] for k in new.labels] == labels[:keep]
    assert np.allclose(new.kinematics, np.asarray([tk.features for tk in ep.ticks[:keep]]),
                       atol=1e-6)
    with pytest.raises(SystemExit):
        main([str(out), "--set", "T_h"])
