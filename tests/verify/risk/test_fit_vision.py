"""Fitting the error model of a vision network: the network reads the filmed frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("pymunk")

from automaton import TaskvetError
from verify.risk.fit import network_streams

VISION = "models/vision/EdSkResNet.pt"


@pytest.fixture(scope="module")
def filmed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from verify.proxy.camera import main

    out = tmp_path_factory.mktemp("filmed") / "heldout.npz"
    assert main([str(out), "--users", "1", "--trials", "1", "--max-time", "3",
                 "--population", "experiment"]) == 0
    return out


def test_a_vision_network_streams_the_filmed_frames_as_deployed(filmed: Path) -> None:
    import perception
    from perception.vision import Observation, load_dataset

    streams, prov = network_streams(VISION, seed=0, users=1, trials=1, data=str(filmed))
    (vt,) = load_dataset(filmed)
    assert "population=EXPERIMENT" in vt.source
    assert prov["frames"] == len(vt.labels) == len(streams[0].truth)
    assert prov["invalid_frames"] == 0 and prov["file"] == str(filmed)
    seg = perception.load_segmenter(VISION)
    seg.reset()
    expect = [seg.update(Observation(im, kin), k / vt.fps)
              for k, (im, kin) in enumerate(zip(vt.frames, vt.kinematics, strict=True))]
    assert list(streams[0].read) == [perception.ACTIONS.index(e.action) for e in expect]
    assert np.allclose(streams[0].alpha, [e.alpha for e in expect])


def test_a_kinematic_network_reads_the_filmed_sets_kinematics(filmed: Path) -> None:
    import perception
    from perception.vision import load_dataset

    streams, _ = network_streams("models/tifc.pt", seed=0, users=1, trials=1, data=str(filmed))
    (vt,) = load_dataset(filmed)
    seg = perception.load_segmenter("models/tifc.pt")
    seg.reset()
    expect = [seg.update(row, k / vt.fps) for k, row in enumerate(vt.kinematics)]
    assert list(streams[0].read) == [perception.ACTIONS.index(e.action) for e in expect]


def test_a_vision_network_without_frames_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(TaskvetError, match="vision network: give --data a filmed data set"):
        network_streams(VISION, seed=0, users=1, trials=1)
