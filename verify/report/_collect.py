"""Gather the evidence of a report: check, mutants, fuzzing, replays, monitors, perception.

Everything here produces plain JSON data (the report is its single source of truth); files it
makes (counterexample traces, fuzz traces, replay animations) go under ``OUT/artifacts`` and are
named in the data by a path relative to ``OUT`` and their sha256.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

from automaton import Spec, TaskvetError, compile, read_trace
from automaton.analysis import console
from automaton.graph import to_dot
from automaton.model import BoolDomain, EnumDomain, Hold, RealDomain
from automaton.trace import dump_samples

from ._diagram import report_dot

Progress = Callable[[str, float, float], None]
"""``progress(phase, done, total)``: called as each phase advances."""

ARTIFACTS = "artifacts"

CONTEXT_OF_USE = (
    "The task supervisor of a semi-autonomous surgical-assistant arm (modelled on the SARAS "
    "ring-transfer task): it turns perception's reading of the surgeon's action and its "
    "confidence into the arm's commands. This report reviews the supervisor '{name}' as "
    "specified in {file}, its hazard analysis and the evidence for it; it is not a clinical "
    "validation of the robot, its controller or its perception."
)
PROXY_IS = [
    "a closed-loop check that a supervisor trace drives the thesis MPC and a rigid-body 2D "
    "model of the two tools to the intended physical outcome (ring delivered, clearance kept, "
    "speed within alpha times u_max)",
    "a way to see what a counterexample means physically, as an animation",
]
PROXY_IS_NOT = [
    "evidence about real tissue, real instruments, 3D kinematics, trocar forces or sensor noise",
    "a proof: a replay is one run with one seed of the surgeon's motion",
    "a model of perception errors beyond what the trace itself says (alpha, action)",
]
LIMITATIONS = [
    "The proofs are exact for the compiled supervisor over all input sequences, but only for "
    "the properties written in the spec: a hazard is only as well covered as its requirements "
    "and their properties.",
    "Liveness verdicts (leads_to, LTL with future operators) hold under the stated "
    "assumptions only; if an assumption fails in the operating room, so may the verdict.",
    "The fuzzing bound is statistical: it bounds the probability of a violation under the fuzz "
    "campaign's input distribution, not under the operating room's.",
    "The 2D proxy replay is evidence about the plant only as far as the proxy resembles it "
    "(see the context of use).",
    "Perception figures come from the synthetic pick-and-place benchmark, not from recordings "
    "of surgeons.",
]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _plain(value: Any) -> Any:
    """JSON-able data: tuples to lists, non-finite floats to None, Fractions to floats."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Fraction):
        return float(value)
    if isinstance(value, bool | int | str) or value is None:
        return value
    if hasattr(value, "_asdict"):
        return _plain(value._asdict())
    return str(value)


def _strip_timings(value: Any) -> Any:
    """Drop wall-clock fields (``seconds``, ``timings``): the report must be reproducible."""
    if isinstance(value, dict):
        return {
            k: _strip_timings(v) for k, v in value.items() if k not in ("seconds", "timings")
        }
    if isinstance(value, list):
        return [_strip_timings(v) for v in value]
    return value


def _timed_each(it: Iterator[Any], seconds: dict[str, float]) -> Iterator[Any]:
    """``it``'s items; ``seconds[item.name]`` is how long each took to produce."""
    t = time.perf_counter()
    for item in it:
        seconds[item.name] = round(time.perf_counter() - t, 6)
        yield item
        t = time.perf_counter()


def _not_run(reason: str) -> dict[str, Any]:
    return {"status": "not run", "reason": reason}


def _optional(module: str, what: str) -> tuple[Any, str | None]:
    """The module, or None and why it could not be used."""
    try:
        return importlib.import_module(module), None
    except ImportError as exc:
        return None, f"{module} is not available ({what}): {exc}"


# ------------------------------------------------------------------------------ the automaton


def _domain(d: Any) -> dict[str, Any]:
    if isinstance(d, EnumDomain):
        return {"type": "enum", "values": list(d.values)}
    if isinstance(d, RealDomain):
        return {"type": "real", "min": _plain(d.min), "max": _plain(d.max)}
    assert isinstance(d, BoolDomain)
    return {"type": "bool"}


def _output_text(spec: Spec, state: str, output: str) -> str:
    value = spec.states[state].outputs[output]
    if isinstance(value, Hold):
        return "hold"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str | float | int):
        return str(value)
    from automaton import expr as ex

    return ex.unparse(value)


def _thresholds(spec: Spec) -> dict[str, list[list[Any]]]:
    """For each real input, the parameters its guards and timers compare it with."""
    from automaton import expr as ex

    exprs = [t.when for t in spec.transitions] + [t.while_ for t in spec.timers.values()]
    out: dict[str, list[list[Any]]] = {}
    for name, inp in spec.inputs.items():
        if not isinstance(inp.domain, RealDomain):
            continue
        found: dict[str, float] = {}
        for e in exprs:
            names = ex.names(e)
            if name in names:
                for p in sorted(names & set(spec.parameters)):
                    found[p] = float(spec.parameters[p].value)
        out[name] = [[p, v] for p, v in sorted(found.items(), key=lambda kv: kv[1])]
    return out


def _line(spec: Spec, path: str) -> int:
    node = spec.source.node(path)
    return node.line if node is not None else 1


def _asks_operator(spec: Spec) -> set[str]:
    """The states where the operator says which action comes next (UI), from the guards."""
    action = spec.inputs.get("action")
    if action is None or not isinstance(action.domain, EnumDomain) or "user" not in spec.inputs:
        return set()
    found = console(spec, "user", action.domain.values)
    return set(found.asks) if found is not None else set()


def automaton_section(spec: Spec) -> dict[str, Any]:
    """States, transitions, inputs, outputs, timers and the DOT text of the diagram."""
    asks = _asks_operator(spec)
    return {
        "dot": report_dot(spec),
        "dot_full": to_dot(spec),
        "thresholds": _thresholds(spec),
        "period": repr(float(spec.period)),
        "parameters": {n: str(float(p.value)) for n, p in spec.parameters.items()},
        "inputs": [
            {"name": n, **_domain(i.domain), "default": _plain(i.default),
             "description": i.description}
            for n, i in spec.inputs.items()
        ],
        "outputs": [
            {"name": n, **_domain(o.domain), "description": o.description}
            for n, o in spec.outputs.items()
        ],
        "timers": [
            {"name": n, "while": t.text, "description": t.description}
            for n, t in spec.timers.items()
        ],
        "states": [
            {
                "name": s.name,
                "initial": s.initial,
                "final": s.final,
                "description": s.description,
                "outputs": {o: _output_text(spec, s.name, o) for o in spec.outputs},
                "asks_operator": s.name in asks,
            }
            for s in spec.states.values()
        ],
        "on_invalid": spec.on_invalid,
        "transitions": [
            {
                "index": t.index,
                "name": t.name,
                "from": list(t.sources),
                "to": t.target,
                "when": t.when_text,
                "reset": list(t.reset),
                "description": t.description,
                "line": _line(spec, t.path),
            }
            for t in spec.transitions
        ],
    }


# ----------------------------------------------------------------------------- the evidence


class Collector:
    """Runs each kind of evidence and keeps its JSON; one instance per report."""

    def __init__(
        self,
        spec: Spec,
        out_dir: Path,
        *,
        seed: int,
        fuzz_budget: int,
        progress: Progress | None,
    ) -> None:
        self.spec = spec
        self.out = out_dir
        self.seed = seed
        self.fuzz_budget = fuzz_budget
        self.progress = progress or (lambda phase, done, total: None)
        self.artifacts = out_dir / ARTIFACTS
        self.anomalies: list[dict[str, str]] = []

    def artifact(self, *parts: str) -> Path:
        path = self.artifacts.joinpath(*parts)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def rel(self, path: Path) -> str:
        return path.resolve().relative_to(self.out.resolve()).as_posix()

    # ------------------------------------------------------------------ check and mutants

    def check(self) -> tuple[Any, dict[str, Any], dict[str, float]]:
        """The check's report, its JSON, and the seconds each result took (the abstraction
        they share is timed as the phase)."""
        from verify.check.checker import Report, abstraction_of, results
        from verify.logic.properties import parse_properties

        self.progress("check", 0, 1)
        t0 = time.perf_counter()
        a = abstraction_of(self.spec)
        seconds: dict[str, float] = {}
        collected = []
        for r in _timed_each(results(self.spec, a), seconds):
            collected.append(r)
        order = {p.name: k for k, p in enumerate(parse_properties(self.spec))}
        builtins = [r for r in collected if r.kind == "builtin"]
        props = sorted((r for r in collected if r.kind != "builtin"), key=lambda r: order[r.name])
        report = Report(spec=self.spec, results=tuple(builtins + props),
                        configurations=len(a.configs), edges=a.n_edges,
                        seconds=time.perf_counter() - t0)
        self.progress("check", 1, 1)
        sup = compile(self.spec)
        items = []
        for r in report.results:
            item = _plain(r.to_json())
            item["line"] = r.line
            if r.counterexample is not None:
                ticks = sup.run(r.counterexample.samples)
                for step, tick in zip(item["counterexample"]["steps"], ticks, strict=True):
                    step["transition"] = tick.transition
                    step["invalid"] = tick.invalid
                path = self.artifact("counterexamples", f"{r.name}.jsonl")
                path.write_text(dump_samples(r.counterexample.samples))
                item["counterexample"]["trace"] = self.rel(path)
                item["counterexample"]["witness"] = r.status == "holds"
            items.append(item)
        data = {
            "configurations": report.configurations,
            "edges": report.edges,
            "results": items,
        }
        return report, data, seconds

    def mutants(self, report: Any, enabled: bool, workers: int = 1) -> dict[str, Any]:
        if not enabled:
            return _not_run("mutation analysis was turned off by the caller")
        from verify.check import mutation as mut

        run = mut.mutation_run(
            self.spec,
            report,
            progress=lambda done, total: self.progress("mutants", done, total),
            workers=workers,
        )
        data = dict(run.to_json())
        data["status"] = "run"
        return data

    # -------------------------------------------------------------------------- fuzzing

    def fuzz(self) -> dict[str, Any]:
        campaign, why = _optional("verify.fuzz.campaign", "the fuzz campaign")
        if campaign is None:
            return _not_run(str(why))
        if self.fuzz_budget <= 0:
            return _not_run("--fuzz-budget 0")
        self.progress("fuzz", 0, self.fuzz_budget)
        fuzz_dir = self.artifacts / "fuzz"
        fuzz_dir.mkdir(parents=True, exist_ok=True)
        budget = self.fuzz_budget

        def tick(done: int, *_: Any) -> None:
            self.progress("fuzz", done, budget)

        try:
            c = campaign.fuzz(
                self.spec, budget=budget, seed=self.seed, workers=1, out_dir=fuzz_dir,
                progress=tick,
            )
        except TaskvetError as exc:
            return _not_run(f"the fuzz campaign refused this spec: {exc}")
        self.progress("fuzz", self.fuzz_budget, self.fuzz_budget)
        data: dict[str, Any] = _strip_timings(_plain(c.to_json()))
        for v in data.get("violations", []):
            trace = v.get("trace")
            if isinstance(trace, str) and trace:
                p = Path(trace)
                if not p.is_absolute():
                    p = Path.cwd() / p
                if p.exists():
                    with contextlib.suppress(ValueError):
                        v["trace"] = self.rel(p)
        data["status"] = "run"
        return data

    # ---------------------------------------------------------------------------- replays

    def replays(self, jobs: Sequence[tuple[str, str, list[Any]]]) -> dict[str, Any]:
        """Replay each ``(name, source, samples)`` in the 2D proxy; GIF and timeline per run."""
        module, why = _optional("verify.proxy.replay", "the proxy replay")
        if module is None:
            return _not_run(str(why))
        pictures, why_pictures = _optional("verify.proxy.pictures", "the replay pictures")
        runs = []
        for k, (name, source, samples) in enumerate(jobs):
            self.progress("replay", k, len(jobs))
            item: dict[str, Any] = {"name": name, "source": source, "samples": len(samples)}
            try:
                r = module.replay(self.spec, samples, seed=self.seed)
            except TaskvetError as exc:
                item.update({"status": "not run", "reason": str(exc)})
                runs.append(item)
                continue
            except Exception as exc:  # a crash of the proxy is an anomaly, not a lost report
                item.update({"status": "error", "reason": f"{type(exc).__name__}: {exc}"})
                self.anomalies.append(
                    {"kind": "replay", "name": name, "message": item["reason"]}
                )
                runs.append(item)
                continue
            item["status"] = "run"
            item["replay"] = _strip_timings(_plain(r.to_json()))
            item["outcome"] = item["replay"].pop("outcome")
            if pictures is not None:
                for kind, fn, suffix in (
                    ("animation", pictures.write_animation, "gif"),
                    ("timeline", pictures.write_timeline, "svg"),
                ):
                    path = self.artifact("replay", f"{name}.{suffix}")
                    try:
                        fn(r, path)
                    except Exception as exc:
                        item[f"{kind}_error"] = f"{type(exc).__name__}: {exc}"
                        continue
                    item[kind] = {"path": self.rel(path), "sha256": _sha256(path)}
            else:
                item["pictures"] = why_pictures
            runs.append(item)
        self.progress("replay", len(jobs), len(jobs))
        return {"status": "run", "seed": self.seed, "runs": runs}

    # --------------------------------------------------------------------------- monitors

    def monitor(self, name: str, samples: list[Any]) -> dict[str, Any]:
        module, why = _optional("verify.fuzz.monitor", "runtime monitors")
        if module is None:
            return _not_run(str(why))
        run = module.monitor_trace(self.spec, samples)
        return {
            "status": "run",
            "trace": name,
            "ticks": len(run.ticks),
            "monitored": list(run.monitored),
            "violations": [_plain(v._asdict()) for v in run.violations],
            "final_state": run.ticks[-1].state if run.ticks else None,
        }

    # ------------------------------------------------------------------------- perception

    def perception(self, model: Path | None, trials: Path | None = None) -> dict[str, Any]:
        if model is None:
            return _not_run("no --perception MODEL was given")
        from ._perception import evaluate

        self.progress("perception", 0, 1)
        data = evaluate(model, seed=self.seed, progress=self.progress, data=trials)
        self.progress("perception", 1, 1)
        return data


def read_nominal(path: Path | None) -> tuple[list[Any] | None, str]:
    """The nominal trace's samples, or None and why not."""
    if path is None:
        return None, "no nominal trace"
    if not path.exists():
        return None, f"no nominal trace at {path}"
    return list(read_trace(str(path))), str(path)
