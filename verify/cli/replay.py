"""``taskvet replay``: a trace in the 2D pymunk proxy, closed loop, with pictures.

    taskvet replay SPEC TRACE [--gif F] [--mp4 F] [--plot F] [--json F|-] [--seed S]
                   [--model MODEL [--lookahead-model AHEAD]] [--set K=V]

Exit 0 when every physical safety condition held (clearance at and between samples, speed
limit, no collision), 1 when one did not, 2 on spec, trace or usage errors.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import click

from verify.cli.options import load_spec, set_option


def _mm(x: float) -> str:
    return f"{1000 * x:.2f} mm" if math.isfinite(x) else "none"


def _echo(r: Any, *, trace: str, seed: int) -> None:
    """The replay's outcome for a reader."""
    model = r.spec
    o = r.outcome
    cfg = r.config
    hz = 1 / model.period
    click.echo(
        f"{trace}: {r.samples} samples, {r.ticks} ticks ({len(r.records) / cfg.mpc_hz:.1f} s)"
        f"; supervisor {float(hz):g} Hz, MPC {cfg.mpc_hz} Hz, physics {cfg.physics_hz} Hz;"
        f" seed {seed}"
    )
    click.echo(
        "realisable:     " + ("yes" if o.realisable else f"no - {o.divergence}")
    )
    delivered = "yes" if o.ring_delivered else "no"
    where = o.ring_target or "no target"
    click.echo(f"ring delivered: {delivered} (on {where}; the right one is "
               f"{cfg.layout.ring_colour})")
    ok_c = o.min_clearance >= o.d_s - cfg.clearance_tolerance and (
        o.min_clearance_between >= o.d_s - cfg.clearance_tolerance
    )
    click.echo(
        f"clearance:      {_mm(o.min_clearance)} at samples, {_mm(o.min_clearance_between)}"
        f" between (d_s {_mm(o.d_s)}): {'ok' if ok_c else 'VIOLATED'}"
        + ("; the capsules touched" if o.collision else "")
    )
    ratio = "inf" if not math.isfinite(o.max_speed_ratio) else f"{o.max_speed_ratio:.4f}"
    click.echo(
        f"speed:          max |v| / (alpha u_max) = {ratio}: "
        f"{'ok' if o.speed_ok else 'VIOLATED'}"
    )
    click.echo(f"task time:      {o.task_time:.1f} s")
    click.echo(f"states visited: {' '.join(o.states_visited)}")
    extra = []
    if o.held_ticks:
        extra.append(f"{o.held_ticks} ticks held for the plant")
    if o.fallbacks:
        extra.append(f"{o.fallbacks} MPC fallbacks")
    if o.invalid_samples:
        extra.append(f"{o.invalid_samples} invalid samples")
    click.echo(f"safe:           {'yes' if o.safe else 'NO'}"
               + (f" ({', '.join(extra)})" if extra else ""))
    for n, why in r.invalid:
        click.echo(f"invalid:        line {n}: {why}")


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.argument("trace", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--gif", "gif", type=click.Path(dir_okay=False), help="Write an animation (GIF).")
@click.option("--mp4", "mp4", type=click.Path(dir_okay=False),
              help="Write an animation (MP4; needs ffmpeg).")
@click.option("--plot", "plot", type=click.Path(dir_okay=False),
              help="Write the timeline plot (.png or .svg).")
@click.option("--json", "json_out", metavar="FILE|-", help="Write outcome and summary as JSON.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the surgeon's motion.")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="A perception network that reads the scene and replaces the trace's "
              "action and alpha (needs taskvet[perception]).")
@click.option("--lookahead-model", type=click.Path(dir_okay=False), default=None,
              help="With --model: a network trained on labels ahead, whose predicted "
              "confidence the MPC plans with (as taskvet experiment --lookahead-model).")
@set_option
def replay(
    spec: str, trace: str, gif: str | None, mp4: str | None, plot: str | None,
    json_out: str | None, seed: int, model_path: str | None, lookahead_model: str | None,
    sets: tuple[str, ...],
) -> None:
    """Replay TRACE in the 2D proxy: SPEC's supervisor, the MPC and pymunk in closed loop.

    at_goal comes from the proxy, not the trace; the replay says whether the trace is
    realisable and where it diverged. Exit 0 when every physical safety condition held,
    1 when one did not.
    """
    from pathlib import Path

    from automaton import read_trace
    from verify.proxy.replay import replay as run_replay

    model = load_spec(spec, sets)
    samples = list(read_trace(trace))
    for path, suffixes in ((gif, (".gif",)), (mp4, (".mp4",)), (plot, (".png", ".svg"))):
        if path is not None and Path(path).suffix.lower() not in suffixes:
            raise click.UsageError(f"{path}: expected a file ending in {' or '.join(suffixes)}")
    if lookahead_model is not None and model_path is None:
        raise click.UsageError("--lookahead-model needs --model (the current network)")
    segmenter = None
    if model_path is not None:
        import perception
        from verify.proxy.camera import in_the_loop
        from verify.proxy.lookahead import load_ahead

        segmenter = (in_the_loop(perception.load_segmenter(model_path))
                     if lookahead_model is None else load_ahead(model_path, lookahead_model))
        perception.set_threads(1)
    r = run_replay(model, samples, seed=seed, segmenter=segmenter)
    o = r.outcome
    if json_out is not None:
        text = json.dumps(r.to_json(), indent=2) + "\n"
        if json_out == "-":
            sys.stdout.write(text)
        else:
            Path(json_out).parent.mkdir(parents=True, exist_ok=True)
            Path(json_out).write_text(text)
    if json_out != "-":
        _echo(r, trace=trace, seed=seed)
    if gif is not None or mp4 is not None or plot is not None:
        from verify.proxy.pictures import write_animation, write_timeline

        for path in (gif, mp4):
            if path is not None:
                Path(path).parent.mkdir(parents=True, exist_ok=True)
                write_animation(r, path)
        if plot is not None:
            Path(plot).parent.mkdir(parents=True, exist_ok=True)
            write_timeline(r, plot)
    if not o.safe:
        raise click.exceptions.Exit(1)
