"""The proxy's endoscope: RGB frames of the 2D scene, as a camera above the plane sees it.

A :class:`SceneSnapshot` is what the camera needs of one instant of the scene (both tools'
trocar, tip and jaw opening; the ring, whether a tool holds it and whether tissue hides it;
the targets and the exchange area), in the proxy's plane coordinates (metres).
:func:`snapshot` takes it from a live :class:`PickAndPlace`; :func:`snapshot_from_features`
builds it from a perception frame in the benchmark's unit square (the kinematic layout of
:func:`verify.proxy.replay.features`).

:class:`Camera` renders a snapshot as a ``size x size`` RGB ``uint8`` image (96 x 96 by
default; one frame per call, the data are recorded at 10 fps). Every camera drawn from a seed
differs the way real endoscopes do: global gain and per-channel colour jitter (lighting, white
balance), a Gaussian blur of 0-1 px (focus), a small fixed rotation and zoom plus a per-frame
shake (an AR(1) walk of up to ~1.5 px), 2-4 specular spots on the tissue that flicker, sensor
noise, and vignetting. Tools are drawn after the ring, so a tool passing over the ring hides
part of it; a ring the trial marks invisible lies under a tissue flap. The same seed gives the
same bytes: all randomness comes from ``numpy.random.default_rng([seed, ...])``, drawn in frame
order.

>>> from verify.proxy.scene import PickAndPlace
>>> cam = Camera(seed=0)
>>> img = cam.render(snapshot(PickAndPlace()))
>>> img.shape, img.dtype.name
((96, 96, 3), 'uint8')
>>> bool((Camera(seed=0).render(snapshot(PickAndPlace())) == img).all())
True
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from verify.proxy.scene import Layout, PickAndPlace

if TYPE_CHECKING:
    from perception import Estimate
    from perception.synthetic import Trial
    from perception.vision import VisionTrial
    from verify.proxy.episodes import Episode
    from verify.proxy.episodes import SceneSnapshot as EpisodeScene

__all__ = [
    "COLOURS",
    "Camera",
    "CameraSegmenter",
    "CameraStyle",
    "SceneSnapshot",
    "from_episode",
    "in_the_loop",
    "render_benchmark",
    "render_episode",
    "render_episodes",
    "render_trial",
    "snapshot",
    "snapshot_from_features",
]

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float]

#: RGB (0..1) of the named scene colours (targets and ring).
COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.12, 0.10),
    "green": (0.15, 0.70, 0.20),
    "blue": (0.15, 0.30, 0.85),
    "yellow": (0.90, 0.80, 0.15),
}
_TISSUE = (0.78, 0.46, 0.42)
_SHAFT = (0.62, 0.64, 0.66)
_JAW = (0.30, 0.31, 0.33)
_JAW_LENGTH = 0.005  # m
_JAW_SPREAD = math.radians(28.0)  # half-angle of a fully open jaw


@dataclass(frozen=True, slots=True)
class SceneSnapshot:
    """One instant of the scene as the camera sees it (plane coordinates, metres).

    ``*_jaw`` is the jaw opening, 1 open and 0 closed. ``ring_visible`` false means tissue
    covers the ring (the hard case of a tracker losing sight).
    """

    as_trocar: Point
    as_tip: Point
    as_jaw: float
    ms_trocar: Point
    ms_tip: Point
    ms_jaw: float
    ring: Point
    ring_held: bool
    ring_visible: bool = True
    ring_colour: str = "red"
    targets: tuple[tuple[str, Point], ...] = Layout().targets
    exchange: Point = Layout().exchange
    exchange_radius: float = Layout().exchange_radius
    target_radius: float = Layout().target_radius
    ring_radius: float = Layout().ring_radius
    tool_radius: float = Layout().tool_radius


def snapshot(world: PickAndPlace, *, ring_visible: bool | None = None) -> SceneSnapshot:
    """The snapshot of a live proxy scene (the jaws as they open and close; the ring under
    tissue while its tracker has lost it, unless ``ring_visible`` says otherwise)."""
    lay = world.layout
    seen = bool(getattr(world, "ring_visible", True)) if ring_visible is None else ring_visible
    jaw = getattr(world, "jaw", None)
    ax, ay = world.scene.tip_xy(world.AS)
    mx, my = world.scene.tip_xy(world.MS)
    return SceneSnapshot(
        as_trocar=lay.assist_trocar,
        as_tip=(ax, ay),
        as_jaw=float(jaw[world.AS]) if jaw else 0.0 if world.gripper_closed[world.AS] else 1.0,
        ms_trocar=lay.surgeon_trocar,
        ms_tip=(mx, my),
        ms_jaw=float(jaw[world.MS]) if jaw else 0.0 if world.gripper_closed[world.MS] else 1.0,
        ring=(float(world.ring[0]), float(world.ring[1])),
        ring_held=world.holder is not None,
        ring_visible=seen,
        ring_colour=lay.ring_colour,
        targets=lay.targets,
        exchange=lay.exchange,
        exchange_radius=lay.exchange_radius,
        target_radius=lay.target_radius,
        ring_radius=lay.ring_radius,
        tool_radius=lay.tool_radius,
    )


def from_episode(scene: EpisodeScene, *, tracker_hides_ring: bool = True) -> SceneSnapshot:
    """The camera's snapshot of a closed-loop episode's tick (:mod:`verify.proxy.episodes`).

    ``tracker_hides_ring``: a tick where the ring tracker lost the ring shows it under tissue
    (the camera and the tracker agree on what is hidden)."""
    return SceneSnapshot(
        as_trocar=scene.assistant.trocar,
        as_tip=scene.assistant.tip,
        as_jaw=scene.assistant.jaw,
        ms_trocar=scene.surgeon.trocar,
        ms_tip=scene.surgeon.tip,
        ms_jaw=scene.surgeon.jaw,
        ring=scene.ring,
        ring_held=scene.ring_holder is not None,
        ring_visible=scene.ring_visible or not tracker_hides_ring,
        ring_colour=scene.ring_colour,
        targets=scene.targets,
        exchange=scene.exchange,
        exchange_radius=scene.exchange_radius,
        target_radius=scene.target_radius,
        ring_radius=scene.ring_radius,
        tool_radius=scene.assistant.radius,
    )


def snapshot_from_features(
    features: Sequence[float] | FloatArray,
    *,
    layout: Layout | None = None,
    target: Point | None = None,
    exchange: Point | None = None,
) -> SceneSnapshot:
    """A snapshot from one kinematic frame in the benchmark's unit square
    (``ms_x, ms_y, ms_grip, as_x, as_y, as_grip, ring_x, ring_y, ring_visible``).

    ``target`` (unit square) moves the ring colour's target there, the other targets keeping
    their offsets from it; ``exchange`` (unit square) moves the exchange area.
    """
    lay = Layout() if layout is None else layout
    f = np.asarray(features, dtype=np.float64)

    def plane(u: float, v: float) -> Point:
        return (float((u - 0.5) * lay.scale), float((v - 0.5) * lay.scale))

    targets = lay.targets
    if target is not None:
        tx, ty = plane(*target)
        rx, ry = lay.target()
        targets = tuple((n, (tx + p[0] - rx, ty + p[1] - ry)) for n, p in lay.targets)
    ring_held = (f[2] < 0.5 and _near(f[0:2], f[6:8])) or (f[5] < 0.5 and _near(f[3:5], f[6:8]))
    return SceneSnapshot(
        as_trocar=lay.assist_trocar,
        as_tip=plane(f[3], f[4]),
        as_jaw=float(np.clip(f[5], 0.0, 1.0)),
        ms_trocar=lay.surgeon_trocar,
        ms_tip=plane(f[0], f[1]),
        ms_jaw=float(np.clip(f[2], 0.0, 1.0)),
        ring=plane(f[6], f[7]),
        ring_held=bool(ring_held),
        ring_visible=bool(f[8] >= 0.5),
        ring_colour=lay.ring_colour,
        targets=targets,
        exchange=lay.exchange if exchange is None else plane(*exchange),
        exchange_radius=lay.exchange_radius,
        target_radius=lay.target_radius,
        ring_radius=lay.ring_radius,
        tool_radius=lay.tool_radius,
    )


def _near(tip: FloatArray, ring: FloatArray) -> bool:
    return bool(np.hypot(*(tip - ring)) < 0.05)


@dataclass(frozen=True, slots=True)
class CameraStyle:
    """The per-seed optics and lighting of one camera (drawn by :meth:`CameraStyle.draw`)."""

    gain: float = 1.0
    channel: tuple[float, float, float] = (1.0, 1.0, 1.0)
    blur_px: float = 0.0
    rotation: float = 0.0
    zoom: float = 1.0
    shake_px: float = 0.0
    noise: float = 0.01
    spots: tuple[tuple[float, float, float, float], ...] = field(default=())
    texture: tuple[tuple[float, float, float, float], ...] = field(default=())

    @classmethod
    def draw(cls, rng: np.random.Generator, view: float) -> CameraStyle:
        """A random style; ``view`` is the side of the viewed square (m)."""
        n_spots = int(rng.integers(2, 5))
        spots = tuple(
            (float(rng.uniform(-0.45, 0.45) * view), float(rng.uniform(-0.45, 0.45) * view),
             float(rng.uniform(0.010, 0.025) * view), float(rng.uniform(0.5, 0.9)))
            for _ in range(n_spots)
        )
        texture = tuple(
            (float(rng.uniform(2.0, 7.0) / view), float(rng.uniform(0, 2 * math.pi)),
             float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(0.01, 0.04)))
            for _ in range(4)
        )
        ch = rng.uniform(0.92, 1.08, size=3)
        return cls(
            gain=float(rng.uniform(0.75, 1.2)),
            channel=(float(ch[0]), float(ch[1]), float(ch[2])),
            blur_px=float(rng.uniform(0.0, 1.0)),
            rotation=float(rng.uniform(-math.radians(3), math.radians(3))),
            zoom=float(rng.uniform(0.95, 1.05)),
            shake_px=float(rng.uniform(0.0, 1.5)),
            noise=float(rng.uniform(0.005, 0.02)),
            spots=spots,
            texture=texture,
        )


class Camera:
    """Renders :class:`SceneSnapshot` values as RGB frames; stateful only in its shake and
    flicker, which advance one step per :meth:`render` (call :meth:`reset` for a new trial).

    Parameters
    ----------
    seed : int or sequence of int
        Seed of the camera's style and of its per-frame randomness.
    size : int
        Image side in pixels (96: the thesis's frames are small after resizing).
    view : float
        Side of the square of the plane in view, metres, centred on ``centre``.
    style : CameraStyle, optional
        Fixed optics instead of the seed's (the ideal camera: ``CameraStyle()``).
    """

    def __init__(
        self,
        seed: int | Sequence[int] = 0,
        *,
        size: int = 96,
        view: float = Layout().scale,
        centre: Point = (0.0, 0.0),
        style: CameraStyle | None = None,
    ) -> None:
        if size < 16:
            raise ValueError(f"size={size}: a frame needs at least 16 pixels a side")
        self.seed = [int(s) for s in ([seed] if isinstance(seed, int) else seed)]
        self.size, self.view, self.centre = size, float(view), centre
        self.style = CameraStyle.draw(np.random.default_rng([*self.seed, 1]), self.view) \
            if style is None else style
        s = (np.arange(size) + 0.5) / size - 0.5
        self._u, self._v = np.meshgrid(s, -s)  # image x right, y up (row 0 at the top)
        self._vignette = 1.0 - 0.35 * np.clip(np.hypot(self._u, self._v) / 0.7, 0, 1) ** 2
        self.reset()

    def reset(self) -> None:
        """Start a new stream: the shake and flicker restart from the seed."""
        self._rng = np.random.default_rng([*self.seed, 2])
        self._shake = np.zeros(2)
        self.frames = 0

    @property
    def metres_per_pixel(self) -> float:
        return self.view / self.size

    def _grid(self) -> tuple[FloatArray, FloatArray]:
        """Plane coordinates of every pixel centre for this frame (shake, rotation, zoom)."""
        st = self.style
        rho = 0.8
        self._shake = rho * self._shake + math.sqrt(1 - rho * rho) * self._rng.normal(
            0.0, st.shake_px, size=2
        )
        off = self._shake * self.metres_per_pixel
        c, s = math.cos(st.rotation), math.sin(st.rotation)
        scale = self.view / st.zoom
        x = self.centre[0] + off[0] + scale * (c * self._u - s * self._v)
        y = self.centre[1] + off[1] + scale * (s * self._u + c * self._v)
        return x, y

    def render(self, snap: SceneSnapshot) -> npt.NDArray[np.uint8]:
        """The next frame: ``(size, size, 3)`` uint8 RGB."""
        x, y = self._grid()
        px = self.metres_per_pixel / self.style.zoom
        img = self._tissue(x, y)
        _paint(img, _disc_cov(x, y, snap.exchange, snap.exchange_radius, px, ring=0.0012),
               (0.92, 0.90, 0.85))
        for name, pos in snap.targets:
            _paint(img, _disc_cov(x, y, pos, snap.target_radius, px), COLOURS.get(name, _JAW))
        ring_col = COLOURS.get(snap.ring_colour, COLOURS["red"])
        _paint(img, _disc_cov(x, y, snap.ring, snap.ring_radius, px, ring=0.0016), ring_col)
        if not snap.ring_visible:
            flap = _disc_cov(x, y, snap.ring, 1.6 * snap.ring_radius, px)
            _paint(img, flap, tuple(0.9 * c for c in _TISSUE))  # type: ignore[arg-type]
        for trocar, tip, jaw in ((snap.ms_trocar, snap.ms_tip, snap.ms_jaw),
                                 (snap.as_trocar, snap.as_tip, snap.as_jaw)):
            self._tool(img, x, y, trocar, tip, jaw, snap.tool_radius, px)
        return self._optics(img, x, y)

    def _tissue(self, x: FloatArray, y: FloatArray) -> FloatArray:
        tex = np.zeros_like(x)
        for k, phase, angle, amp in self.style.texture:
            tex += amp * np.sin(k * (math.cos(angle) * x + math.sin(angle) * y) + phase)
        img = np.empty((*x.shape, 3))
        for i, c in enumerate(_TISSUE):
            img[..., i] = c + tex * (1.0 if i == 0 else 0.6)
        return img

    def _tool(
        self, img: FloatArray, x: FloatArray, y: FloatArray, trocar: Point, tip: Point,
        jaw: float, radius: float, px: float,
    ) -> None:
        d = np.subtract(tip, trocar)
        length = float(np.hypot(*d))
        u = d / length if length > 0 else np.array([0.0, -1.0])
        for sign in (-1.0, 1.0):
            a = sign * _JAW_SPREAD * float(np.clip(jaw, 0.0, 1.0))
            c, s = math.cos(a), math.sin(a)
            dirn = (c * u[0] - s * u[1], s * u[0] + c * u[1])
            end = (tip[0] + _JAW_LENGTH * dirn[0], tip[1] + _JAW_LENGTH * dirn[1])
            _paint(img, _capsule_cov(x, y, tip, end, 0.45 * radius, px), _JAW)
        _paint(img, _capsule_cov(x, y, trocar, tip, radius, px), _SHAFT)
        # a specular streak along the shaft's axis
        _paint(img, 0.6 * _capsule_cov(x, y, trocar, tip, 0.3 * radius, px), (0.95, 0.95, 0.95))

    def _optics(self, img: FloatArray, x: FloatArray, y: FloatArray) -> npt.NDArray[np.uint8]:
        st = self.style
        flicker = self._rng.uniform(0.7, 1.0, size=max(len(st.spots), 1))
        for (sx, sy, r, level), f in zip(st.spots, flicker, strict=False):
            w = level * f * np.exp(-((x - sx) ** 2 + (y - sy) ** 2) / (2 * r * r))
            img += w[..., None] * (1.0 - img)
        if st.blur_px > 0.05:
            img = _blur(img, st.blur_px)
        img = img * (st.gain * self._vignette)[..., None] * np.asarray(st.channel)
        img += self._rng.normal(0.0, st.noise, size=img.shape)
        self.frames += 1
        out: npt.NDArray[np.uint8] = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
        return out


def _paint(img: FloatArray, cov: FloatArray, colour: tuple[float, float, float]) -> None:
    img *= (1.0 - cov)[..., None]
    img += cov[..., None] * np.asarray(colour)


def _coverage(dist: FloatArray, px: float) -> FloatArray:
    """Anti-aliased coverage of a shape from the signed distance of each pixel centre."""
    out: FloatArray = np.clip(0.5 - dist / px, 0.0, 1.0)
    return out


def _capsule_cov(
    x: FloatArray, y: FloatArray, a: Point, b: Point, radius: float, px: float
) -> FloatArray:
    dx, dy = b[0] - a[0], b[1] - a[1]
    ll = dx * dx + dy * dy
    t = np.zeros_like(x) if ll <= 0 else np.clip(((x - a[0]) * dx + (y - a[1]) * dy) / ll, 0, 1)
    dist = np.hypot(x - a[0] - t * dx, y - a[1] - t * dy) - radius
    return _coverage(dist, px)


def _disc_cov(
    x: FloatArray, y: FloatArray, c: Point, radius: float, px: float, ring: float = 0.0
) -> FloatArray:
    r = np.hypot(x - c[0], y - c[1])
    dist = r - radius if ring <= 0 else np.abs(r - radius) - ring / 2
    return _coverage(dist, px)


def _blur(img: FloatArray, sigma: float) -> FloatArray:
    """Separable Gaussian blur (edge pixels repeated)."""
    half = max(1, math.ceil(2.5 * sigma))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    k /= k.sum()
    pad = np.pad(img, ((half, half), (half, half), (0, 0)), mode="edge")
    n = img.shape[0]
    rows = np.zeros((n, pad.shape[1], pad.shape[2]))
    for i in range(len(k)):
        rows += k[i] * pad[i : i + n, :, :]
    out: FloatArray = np.zeros(img.shape)
    for i in range(len(k)):
        out += k[i] * rows[:, i : i + img.shape[1], :]
    return out


class CameraSegmenter:
    """A vision segmenter in the closed loop: films the live scene every tick.

    The loop hands it the world (:meth:`observe`); it renders the frame with its
    :class:`Camera` and passes ``Observation(frame, features)`` to the wrapped segmenter.
    :meth:`reset` restarts both (a new episode).
    """

    def __init__(self, inner: Any, camera: Camera | None = None) -> None:
        self.inner = inner
        self.camera = Camera(0, size=inner.cfg.image_size) if camera is None else camera

    @property
    def feature_dim(self) -> int:
        """Kinematic features per frame."""
        return int(self.inner.feature_dim)

    def reset(self) -> None:
        """Start a new episode."""
        self.camera.reset()
        self.inner.reset()

    def observe(self, world: PickAndPlace, features: Sequence[float], t: float) -> Estimate:
        """Film ``world`` now and estimate the action from the frame and ``features``."""
        from perception.vision import Observation

        image = self.camera.render(snapshot(world))
        return self.inner.update(  # type: ignore[no-any-return]
            Observation(image, np.asarray(features, dtype=np.float32)), t)

    def update(self, features: Any, t: float) -> Estimate:
        """Without the scene there is no frame: pass an Observation through, else invalid."""
        from perception import Estimate

        if isinstance(features, tuple) and len(features) == 2:
            return self.inner.update(features, t)  # type: ignore[no-any-return]
        return Estimate.invalid(float(t), "a camera segmenter needs the scene (observe)")


def in_the_loop(segmenter: Any) -> Any:
    """The segmenter the closed loop runs: a vision network behind a :class:`CameraSegmenter`
    (it films the scene), anything else as it is."""
    if hasattr(getattr(segmenter, "cfg", None), "image_size"):
        return CameraSegmenter(segmenter)
    return segmenter


# ------------------------------------------------------------------ rendered data sets
def _trial_places(features: FloatArray, labels: npt.NDArray[np.int64]) -> tuple[Point, Point]:
    """Where a benchmark trial's target and exchange area are (unit square): the ring where
    it finally lies, and the ring when the surgeon's transport (A03) ends."""
    target = (float(features[-1, 6]), float(features[-1, 7]))
    a03 = np.flatnonzero(labels == 2)
    k = int(a03[-1]) if len(a03) else len(labels) // 2
    return target, (float(features[k, 6]), float(features[k, 7]))


def render_trial(trial: Trial, camera_seed: int, *, size: int = 96,
                 source: str = "") -> VisionTrial:
    """Render one kinematic trial through a camera seeded ``[camera_seed, user, index]``."""
    from perception.vision import VisionTrial

    cam = Camera([camera_seed, trial.user, trial.index], size=size)
    f = np.asarray(trial.features, dtype=np.float64)
    target, exchange = _trial_places(f, trial.labels)
    frames = np.stack([
        cam.render(snapshot_from_features(row, target=target, exchange=exchange)) for row in f
    ])
    return VisionTrial(
        user=trial.user, index=trial.index, frames=frames,
        kinematics=np.asarray(trial.features, dtype=np.float32), labels=trial.labels,
        fps=trial.fps,
        source=f"{source}; camera seed [{camera_seed}, {trial.user}, {trial.index}], {size} px",
    )


def render_episode(episode: Episode, camera_seed: int, *, user: int, index: int,
                   size: int = 96, source: str = "") -> VisionTrial:
    """Film one closed-loop episode through a camera seeded ``[camera_seed, user, index]``:
    its ticks' snapshots, features and true actions become a labelled vision trial."""
    from perception import ACTIONS
    from perception.vision import VisionTrial

    cam = Camera([camera_seed, user, index], size=size)
    frames = np.stack([cam.render(from_episode(tk.scene)) for tk in episode.ticks])
    times = [tk.t for tk in episode.ticks]
    fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 10.0
    return VisionTrial(
        user=user, index=index, frames=frames,
        kinematics=np.asarray([tk.features for tk in episode.ticks], dtype=np.float32),
        labels=np.asarray([ACTIONS.index(tk.label) for tk in episode.ticks], dtype=np.int64),
        fps=round(fps, 6),
        source=f"{source}; camera seed [{camera_seed}, {user}, {index}], {size} px",
    )


#: The surgeon populations by name, at the index of their number in
#: :mod:`verify.proxy.episodes` (``TRAINING``, ``EXPERIMENT``).
_POPULATIONS = ("training", "experiment")


def render_episodes(
    spec_path: str = "specs/pick_and_place.yaml", n_users: int = 4, trials_per_user: int = 3,
    *, camera_seed: int = 0, size: int = 96, model: str | None = None, first_trial: int = 0,
    max_stall: float | None = 8.0, overrides: Mapping[str, str] | None = None,
    max_time: float = 60.0, population: int = 0,
) -> tuple[VisionTrial, ...]:
    """Closed-loop episodes of the training surgeons (``population`` 0,
    :data:`verify.proxy.episodes.TRAINING`; 1 the experiment's, held out), filmed: the
    one-world vision data set.

    Without ``model`` the script's true actions drive the supervisor; with it, that network
    (kinematic or vision, :func:`in_the_loop`) does, so the data hold the situations its own
    readings create (a further round of data aggregation, trials ``first_trial`` onwards).
    Each trial is cut ``max_stall`` seconds into its first stall
    (:func:`verify.proxy.episodes.stall_cut`; None keeps all); ``overrides`` are the spec's
    ``--set`` parameters.
    """
    from dataclasses import replace

    from automaton import load
    from verify.proxy.episodes import Surgeon, run_episode, stall_cut

    spec = load(spec_path, overrides)
    seg = None
    if model is not None:
        import perception

        seg = in_the_loop(perception.load_segmenter(model))
        perception.set_threads(1)
    sets = "".join(f", {k}={v}" for k, v in sorted((overrides or {}).items()))
    driver = f"{model} in the loop" if model is not None else "the script in the loop"
    out = []
    for u in range(n_users):
        for i in range(first_trial, first_trial + trials_per_user):
            ep = run_episode(spec, Surgeon.draw(user=u, trial=i, population=population),
                             segmenter=seg, max_time=max_time)
            if max_stall is not None:
                keep = stall_cut([tk.label for tk in ep.ticks],
                                 round(max_stall / float(spec.period)))
                ep = replace(ep, ticks=ep.ticks[:keep])
            src = (f"verify.proxy.episodes.run_episode({spec_path}{sets}, Surgeon.draw(user={u}, "
                   f"trial={i}, population={_POPULATIONS[population].upper()})), {driver}")
            out.append(render_episode(ep, camera_seed, user=u, index=i, size=size, source=src))
    return tuple(out)


def render_benchmark(
    seed: int = 0, n_users: int = 4, trials_per_user: int = 3, *, camera_seed: int = 0,
    size: int = 96,
) -> tuple[VisionTrial, ...]:
    """The perception benchmark's trials (kinematics and labels), placed in the proxy's
    scene and filmed by its camera, one camera per trial."""
    from perception.synthetic import generate_benchmark

    trials = generate_benchmark(seed=seed, n_users=n_users, trials_per_user=trials_per_user)
    src = (f"perception.synthetic.generate_benchmark(seed={seed}, n_users={n_users}, "
           f"trials_per_user={trials_per_user}) in verify.proxy.camera's scene")
    return tuple(render_trial(t, camera_seed, size=size, source=src) for t in trials)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m verify.proxy.camera OUT.npz [--source episodes|benchmark --users U
    --trials N --camera-seed C --size PX --seed S --spec SPEC]``: render a vision data set.

    Episodes only: ``--model M`` puts network M in the loop, ``--first-trial K`` starts at
    each user's trial K, ``--max-stall S`` cuts a trial S seconds into its first stall,
    ``--set NAME=VALUE`` overrides a spec parameter, ``--after DATA.npz`` writes that data
    set's trials first (aggregation: one file for the next round's training)."""
    import argparse

    from perception.vision import load_dataset, save_dataset

    ap = argparse.ArgumentParser(prog="python -m verify.proxy.camera", description=main.__doc__)
    ap.add_argument("out")
    ap.add_argument("--source", choices=("episodes", "benchmark"), default="episodes",
                    help="closed-loop proxy episodes (one world) or the synthetic benchmark")
    ap.add_argument("--spec", default="specs/pick_and_place.yaml")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--users", type=int, default=4)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--camera-seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--model", default=None, help="the network in the loop (episodes)")
    ap.add_argument("--first-trial", type=int, default=0)
    ap.add_argument("--max-stall", type=float, default=8.0)
    ap.add_argument("--max-time", type=float, default=60.0)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--population", choices=_POPULATIONS, default=_POPULATIONS[0],
                    help="the surgeons (episodes): the training ones or the held-out ones")
    ap.add_argument("--after", default=None, metavar="DATA.npz",
                    help="a data set whose trials come first in OUT")
    ns = ap.parse_args(argv)
    bad = [x for x in ns.set if "=" not in x]
    if bad:
        ap.error(f"--set {bad[0]!r}: write NAME=VALUE")
    if ns.source == "episodes":
        data = render_episodes(
            ns.spec, ns.users, ns.trials, camera_seed=ns.camera_seed, size=ns.size,
            model=ns.model, first_trial=ns.first_trial, max_stall=ns.max_stall,
            overrides=dict(x.split("=", 1) for x in ns.set), max_time=ns.max_time,
            population=_POPULATIONS.index(ns.population))
    else:
        data = render_benchmark(ns.seed, ns.users, ns.trials, camera_seed=ns.camera_seed,
                                size=ns.size)
    if ns.after is not None:
        data = (*load_dataset(ns.after), *data)
    save_dataset(data, ns.out)
    print(f"wrote {len(data)} trials, {sum(len(t.labels) for t in data)} frames to {ns.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
