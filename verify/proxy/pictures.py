"""Pictures of a replay: an animation (GIF with PIL, MP4 through ffmpeg) and a
timeline plot in the style of thesis Fig. 5.7 and 4.7 (matplotlib, PNG or SVG).

Both are deterministic: the same replay gives the same bytes (GIF, PNG; SVG with a fixed hash
salt and no date). PIL and matplotlib come with ``pip install 'taskvet[proxy]'`` and are
imported inside the functions only.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from automaton.errors import TaskvetError
from verify.proxy.replay import Replay

__all__ = ["PictureError", "write_animation", "write_timeline"]

#: Band colours of the supervisor states (unknown states get grey).
STATE_COLOURS: dict[str, str] = {
    "I": "#d9d9d9",
    "GTR": "#9ecae1",
    "G": "#3182bd",
    "GTT": "#a1d99b",
    "R": "#31a354",
    "End": "#fdd0a2",
    "ERR": "#fb6a4a",
    "UI": "#fdae6b",
}
_TARGET_RGB = {"red": (214, 39, 40), "green": (44, 160, 44), "blue": (31, 119, 180)}


class PictureError(TaskvetError, ValueError):
    """A picture cannot be written (unknown suffix, ffmpeg missing); the message says why."""


def _frame_stride(n: int, most: int = 300) -> int:
    return max(1, math.ceil(n / most))


_BACKGROUND = (250, 250, 247)
_ASSIST_OPEN, _ASSIST_CLOSED = (250, 170, 70), (200, 95, 10)
_SURGEON = (120, 120, 120)
_EDGE = (25, 25, 25)
_HEADER = 24
#: The legend under the scene: rows of (icon, label) pairs, and a closing line of text.
_LEGEND_ROWS = (
    (("assistant", "assistant's tool"), ("home", "assistant's home")),
    (("surgeon", "surgeon's tool"), ("waypoint", "MPC waypoint")),
    (("ring", "ring"), ("exchange", "exchange area")),
    (("target", "targets"), ("trocar", "trocars")),
)
_LEGEND_NOTE = "darker tool: gripper closed; red bar: < d_s"
_LEGEND_ROW = 14


def _pale(rgb: tuple[int, int, int], keep: float = 0.45) -> tuple[int, int, int]:
    """``rgb`` mixed with the background: a target's fill, so a ring of its colour shows on it."""
    r, g, b = (round(keep * c + (1 - keep) * p) for c, p in zip(rgb, _BACKGROUND, strict=True))
    return r, g, b


def _ring(d: Any, q: tuple[float, float], rr: float, rgb: tuple[int, int, int]) -> None:
    """The ring as a band of its colour between two dark edges, visible on any target."""
    d.ellipse([q[0] - rr - 1, q[1] - rr - 1, q[0] + rr + 1, q[1] + rr + 1], outline=_EDGE,
              width=5)
    d.ellipse([q[0] - rr, q[1] - rr, q[0] + rr, q[1] + rr], outline=rgb, width=3)


def _legend_icon(d: Any, kind: str, x: float, y: float, ring_rgb: tuple[int, int, int]) -> None:
    """One legend icon, about 16 x 10 px, its left edge at ``x`` and centred on ``y``."""
    if kind in ("assistant", "surgeon"):
        fill = _ASSIST_OPEN if kind == "assistant" else _SURGEON
        d.line([(x + 2, y), (x + 14, y)], fill=fill, width=5)
    elif kind == "home":
        d.rectangle([x + 4, y - 4, x + 12, y + 4], outline=(80, 80, 80))
    elif kind == "waypoint":
        d.line([x + 4, y - 4, x + 12, y + 4], fill=(0, 0, 0), width=1)
        d.line([x + 4, y + 4, x + 12, y - 4], fill=(0, 0, 0), width=1)
    elif kind == "ring":
        _ring(d, (x + 8, y), 4, ring_rgb)
    elif kind == "exchange":
        d.ellipse([x + 3, y - 5, x + 13, y + 5], outline=(150, 150, 150), width=1)
    elif kind == "target":
        for k, rgb in enumerate(_TARGET_RGB.values()):
            d.ellipse([x + 5 * k, y - 3, x + 5 * k + 6, y + 3], fill=_pale(rgb), outline=rgb)
    else:  # trocar
        d.ellipse([x + 5, y - 3, x + 11, y + 3], outline=(0, 0, 0), width=2)


def _legend(d: Any, top: float, width: int, ring_rgb: tuple[int, int, int]) -> None:
    d.line([(0, top), (width, top)], fill=(200, 200, 200), width=1)
    column = width / 2
    for k, row in enumerate(_LEGEND_ROWS):
        y = top + 4 + _LEGEND_ROW * k + _LEGEND_ROW / 2
        for j, (icon, label) in enumerate(row):
            x = 6 + column * j
            _legend_icon(d, icon, x, y, ring_rgb)
            d.text((x + 20, y - 6), label, fill=(30, 30, 30))
    d.text((6, top + 4 + _LEGEND_ROW * len(_LEGEND_ROWS)), _LEGEND_NOTE, fill=(30, 30, 30))


def _frames(r: Replay, scale: float = 2400.0, mode: str = "RGB") -> list[Any]:
    """The animation's frames, RGB or (``mode="P"``) paletted, their colours taken as drawn
    (the GIF then needs no quantising, most of its cost; its text is not antialiased)."""
    from PIL import Image, ImageDraw

    lay = r.config.layout
    x0, x1, y0, y1 = -0.07, 0.07, -0.06, 0.11
    w, scene_h = round((x1 - x0) * scale), round((y1 - y0) * scale)
    legend_h = 8 + _LEGEND_ROW * (len(_LEGEND_ROWS) + 1)
    h = _HEADER + scene_h + legend_h

    def px(p: tuple[float, float] | Any) -> tuple[float, float]:
        return ((float(p[0]) - x0) * scale, (y1 - float(p[1])) * scale + _HEADER)

    def capsule(d: Any, a: Any, b: Any, *, radius: float, fill: tuple[int, int, int]) -> None:
        pa, pb = px(a), px(b)
        rr = radius * scale
        d.line([pa, pb], fill=fill, width=max(1, round(2 * rr)))
        for c in (pa, pb):
            d.ellipse([c[0] - rr, c[1] - rr, c[0] + rr, c[1] + rr], fill=fill)

    def disc(d: Any, c: Any, radius: float, **kw: Any) -> None:
        q = px(c)
        rr = radius * scale
        d.ellipse([q[0] - rr, q[1] - rr, q[0] + rr, q[1] + rr], **kw)

    ring_rgb = _TARGET_RGB.get(lay.ring_colour, (200, 0, 0))
    frames = []
    stride = _frame_stride(len(r.records))
    for s in r.records[::stride]:
        im = Image.new(mode, (w, h), _BACKGROUND)
        d = ImageDraw.Draw(im)
        close = min(s.clearance, s.clearance_between) < r.outcome.d_s
        d.rectangle([0, 0, w, _HEADER - 1], fill=(170, 20, 20) if close else (40, 40, 40))
        d.text((6, 5), f"t={s.t:5.1f}s  {s.state:<4} alpha={s.alpha:.2f}  {s.action}  "
               f"clearance {1000 * s.clearance:.1f} mm", fill=(255, 255, 255))
        disc(d, lay.exchange, lay.exchange_radius, outline=(150, 150, 150), width=1)
        for name, pos in lay.targets:
            rgb = _TARGET_RGB.get(name, (120, 120, 120))
            disc(d, pos, lay.target_radius, fill=_pale(rgb), outline=rgb, width=2)
        capsule(d, lay.surgeon_trocar, s.surgeon_tip, radius=lay.surgeon_radius, fill=_SURGEON)
        capsule(d, lay.assist_trocar, s.tip, radius=lay.tool_radius,
                fill=_ASSIST_CLOSED if s.gripper == "closed" else _ASSIST_OPEN)
        # the fixed marks over the tools, which would otherwise hide them (home at rest)
        q = px(lay.assist_home)
        d.rectangle([q[0] - 4, q[1] - 4, q[0] + 4, q[1] + 4], outline=(80, 80, 80))
        for tro in (lay.assist_trocar, lay.surgeon_trocar):
            disc(d, tro, 0.0025, outline=(0, 0, 0), width=2)
        _ring(d, px(s.ring), lay.ring_radius * scale, ring_rgb)
        if s.speed > 0:
            q = px(s.waypoint)
            d.line([q[0] - 4, q[1] - 4, q[0] + 4, q[1] + 4], fill=(0, 0, 0), width=1)
            d.line([q[0] - 4, q[1] + 4, q[0] + 4, q[1] - 4], fill=(0, 0, 0), width=1)
        _legend(d, _HEADER + scene_h, w, ring_rgb)
        frames.append(im)
    return frames


def write_animation(r: Replay, path: str | Path) -> None:
    """Write the replay as an animation: ``.gif`` (PIL) or ``.mp4`` (ffmpeg).

    Each frame shows both tools as capsules of their true radius through their trocars, the
    ring (its colour between dark edges, so it shows on the target of its colour), the targets
    (pale fills), the exchange area, home, the MPC's waypoint, the state, alpha and the
    clearance (the header turns red below d_s), and a legend of all of them under the scene.
    At most 300 frames (every k-th control step). The same replay gives the same bytes (the
    MP4 is encoded single-threaded with ``-bitexact``).
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise PictureError(f"{out}: an animation is .gif or .mp4, got {suffix or 'no suffix'!r}")
    if not r.records:
        raise PictureError(f"{out}: the replay has no steps to draw")
    ffmpeg = shutil.which("ffmpeg") if suffix == ".mp4" else None
    if suffix == ".mp4" and ffmpeg is None:
        raise PictureError(
            f"{out}: writing MP4 needs ffmpeg on PATH (apt-get install ffmpeg), or use --gif"
        )
    frames = _frames(r, mode="P" if suffix == ".gif" else "RGB")
    stride = _frame_stride(len(r.records))
    fps = r.config.mpc_hz / stride
    if suffix == ".gif":
        frames[0].save(
            out, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0,
            optimize=False,
        )
        return
    w, h = frames[0].size
    w2, h2 = w - w % 2, h - h % 2
    cmd = [
        str(ffmpeg), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
        "-s", f"{w2}x{h2}", "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p",
        "-vcodec", "libx264", "-threads", "1", "-bitexact", str(out),
    ]
    data = b"".join(np.asarray(f)[:h2, :w2].tobytes() for f in frames)
    proc = subprocess.run(cmd, input=data, capture_output=True, check=False)
    if proc.returncode != 0:
        msg = proc.stderr.decode(errors="replace").strip().splitlines()
        raise PictureError(f"{out}: ffmpeg failed: {msg[-1] if msg else proc.returncode}")


def write_timeline(r: Replay, path: str | Path) -> None:
    """Write the timeline plot (thesis Fig. 5.7 / 4.7 style) as ``.png`` or ``.svg``.

    Panels: the speed norm with the α·u_max limit; alpha with ``T_l`` and ``T_h`` (when the
    spec has them); the clearance at and between samples with ``d_s``. The supervisor's states
    are coloured bands behind every panel.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".png", ".svg"):
        raise PictureError(f"{out}: a timeline is .png or .svg, got {suffix or 'no suffix'!r}")
    if not r.records:
        raise PictureError(f"{out}: the replay has no steps to plot")
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    recs = r.records
    dt = 1.0 / r.config.mpc_hz
    t = np.array([s.t for s in recs])
    speed = np.array([math.hypot(*s.v_actual) for s in recs])
    limit = np.array([s.limit for s in recs])
    alpha = np.array([s.alpha for s in recs])
    clear = np.array([s.clearance for s in recs])
    between = np.array([s.clearance_between for s in recs])
    params = {k: float(p.value) for k, p in r.spec.parameters.items()}
    with plt.rc_context({"svg.hashsalt": "taskvet", "font.size": 8, "path.simplify": False}):
        fig, axes = plt.subplots(3, 1, figsize=(8.0, 6.0), sharex=True)
        seen: list[str] = []
        start = 0
        for k in range(1, len(recs) + 1):
            if k == len(recs) or recs[k].state != recs[start].state:
                name = recs[start].state
                colour = STATE_COLOURS.get(name, "#eeeeee")
                for ax in axes:
                    ax.axvspan(t[start], t[k - 1] + dt, color=colour, alpha=0.45, lw=0)
                if name not in seen:
                    seen.append(name)
                start = k
        ax = axes[0]
        ax.step(t, 1000 * limit, where="post", color="k", ls="--", lw=1,
                label=r"$\alpha \cdot u_{max}$")
        ax.step(t, 1000 * speed, where="post", color="C0", lw=1.2, label=r"$\|v\|$")
        ax.set_ylabel("speed (mm/s)")
        ax.legend(loc="upper right", fontsize=7)
        ax = axes[1]
        ax.step(t, alpha, where="post", color="C1", lw=1.2, label=r"$\alpha$")
        for name, ls in (("T_l", ":"), ("T_h", "--")):
            if name in params:
                ax.axhline(params[name], color="k", ls=ls, lw=1, label=name)
        ax.set_ylim(-0.02, 1.05)
        ax.set_ylabel("alpha")
        ax.legend(loc="lower right", fontsize=7)
        ax = axes[2]
        ax.plot(t, 1000 * clear, color="C2", lw=1.2, label="at samples")
        ax.plot(t, 1000 * between, color="C3", lw=0.8, ls="-.", label="between samples")
        ax.axhline(1000 * r.outcome.d_s, color="k", ls="--", lw=1, label="$d_s$")
        ax.set_ylabel("clearance (mm)")
        ax.set_xlabel("time (s)")
        ax.set_ylim(bottom=min(0.0, 1000 * float(np.min(between))))
        ax.legend(loc="upper right", fontsize=7)
        handles = [Patch(color=STATE_COLOURS.get(s, "#eeeeee"), alpha=0.6, label=s) for s in seen]
        fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=7,
                   frameon=False)
        fig.tight_layout(rect=(0, 0, 1, 0.96))
        meta: dict[str, Any] = {"Date": None} if suffix == ".svg" else {}
        fig.savefig(out, format=suffix[1:], dpi=110, metadata=meta)
        plt.close(fig)
