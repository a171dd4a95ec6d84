"""Spec loading: YAML text -> :class:`~automaton.model.Spec`, every problem reported at once.

The loader never stops at the first problem: it records each one as a located
:class:`~automaton.errors.Problem` and goes on, so an author fixes a file in one pass.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path
from types import MappingProxyType

from . import expr as ex
from ._components import Automaton, read_components
from ._hints import did_you_mean, show
from ._safety import hazards, requirements, risk_matrix
from ._scope import constant_value, make_scope, type_of
from ._source import Node, SourceMap, parse_yaml
from .errors import Problem, SpecError
from .model import (
    BoolDomain,
    Domain,
    EnumDomain,
    Hold,
    Input,
    Output,
    OutputValue,
    Parameter,
    RealDomain,
    Spec,
    State,
    Timer,
    Transition,
    Value,
)

FORMAT_VERSION = 1
TOP_KEYS = (
    "taskvet",
    "name",
    "description",
    "period",
    "parameters",
    "inputs",
    "timers",
    "outputs",
    "states",
    "on_invalid",
    "transitions",
    "constraints",
    "properties",
    "assumptions",
    "risks",
    "hazards",
    "requirements",
    "risk",
    "components",
    "variables",
    "environment",
    "choice",
)
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
RESERVED = frozenset({"state", "any", "hold", "prev", *ex.KEYWORDS})
_RESERVED_AS = {
    "state": "the current state in expressions", "any": "the source of a transition from "
    "every state", "hold": "the output value that keeps the last one", "prev": "the "
    "previous-tick operator prev(x)", "in": "the membership keyword (x in [A, B])",
    "and": "a logical keyword", "or": "a logical keyword", "not": "a logical keyword",
    "true": "a boolean", "false": "a boolean",
}


def load_file(path: str | Path, overrides: Mapping[str, str] | None = None) -> Spec:
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        message = f"cannot read the spec: {exc.strerror}"
        raise SpecError([Problem(str(path), 1, 1, "$", message)]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(
            [Problem(str(path), 1, 1, "$", f"the spec is not UTF-8 text (byte {exc.start})")]
        ) from None
    return load_text(text, str(path), overrides, sha256=hashlib.sha256(raw).hexdigest())


def load_text(
    text: str,
    file: str = "<string>",
    overrides: Mapping[str, str] | None = None,
    *,
    sha256: str | None = None,
) -> Spec:
    root, problems = parse_yaml(text, file)
    source = SourceMap(file, root, tuple(text.splitlines()))
    if root is None:
        raise SpecError(problems)
    builder = _Builder(source, problems, dict(overrides or {}))
    spec = builder.build(root, sha256 or hashlib.sha256(text.encode("utf-8")).hexdigest())
    if builder.problems or spec is None:
        raise SpecError(builder.problems)
    return spec


class _Builder:
    def __init__(self, source: SourceMap, problems: list[Problem], overrides: dict[str, str]):
        self.source = source
        self.problems = problems
        self.overrides = overrides
        self.parameter_values: dict[str, Fraction] = {}
        # Names whose uses are not reported again: reserved words (reported where they are
        # declared) and declarations dropped for a problem already reported (one per mistake).
        self.silenced: set[str] = set()
        self.base = "$"  # where the automaton's keys are: "$.components.NAME" in a component
        self.fed: dict[str, Node] = {}  # inputs given as 'from: COMPONENT.OUTPUT'

    # ---------------------------------------------------------------- helpers

    def err(self, node: Node | str, message: str, offset: int = 0) -> None:
        path = node if isinstance(node, str) else node.path
        self.problems.append(self.source.problem(path, message, offset))

    def mapping(self, node: Node | None, what: str) -> dict[str, Node] | None:
        if node is None:
            return None
        if node.kind != "mapping":
            if node.value is None:
                return {}
            self.err(node, f"{what} must be a mapping, got {show(node)}")
            return None
        value: dict[str, Node] = node.value
        return value

    def keys(self, node: Node, allowed: tuple[str, ...], what: str) -> None:
        for key, child in node.items():
            if key not in allowed:
                self.err(
                    child,
                    f"unknown key {key!r} in {what}{did_you_mean(key, allowed)} "
                    f"(allowed: {', '.join(allowed)})",
                )

    def string(self, node: Node | None, what: str, *, required: bool = False) -> str | None:
        if node is None:
            return None
        if node.kind != "scalar" or not isinstance(node.value, str):
            self.err(node, f"{what} must be a string, got {show(node)}")
            return None
        if required and not node.value.strip():
            self.err(node, f"{what} must not be empty")
            return None
        return node.value

    def number(self, node: Node, what: str) -> Fraction | None:
        """An exact number from a plain scalar as written (``0.1`` is exactly 1/10)."""
        if (
            node.kind == "scalar"
            and node.plain
            and node.text is not None
            and not isinstance(node.value, bool)
            and _DECIMAL.match(node.text.strip().replace("_", ""))
        ):
            return Fraction(node.text.strip().replace("_", ""))
        self.err(node, f"{what} must be a number written as a decimal, got {show(node)}")
        return None

    def identifier(self, key: str, node: Node, what: str) -> bool:
        if not _IDENT.match(key):
            self.err(node, f"{what} name {key!r} must be a plain name (letters, digits, _)")
            return False
        return not self.reserved(key, node, what)

    def reserved(self, name: str, node: Node | str, what: str) -> bool:
        """Whether ``name`` is a word of the language; if so, one error at its declaration
        (later uses of it are not reported again)."""
        if name not in RESERVED:
            return False
        self.silenced.add(name)
        other = f"{name}_{what.split()[-1]}"
        if what in ("state", "enum value"):  # names are case-sensitive
            other = f"{name[:1].upper()}{name[1:]}' or '{other}"
        message = (f"{what} name {name!r} is reserved by the spec language: it is "
                   f"{_RESERVED_AS[name]}; choose another name, e.g. '{other}'")
        self.err_at_name(node, name, message)
        return True

    def err_at_name(self, node: Node | str, name: str, message: str) -> None:
        """An error at the key that declares ``name`` (``node`` its value), else at ``node``."""
        path = node if isinstance(node, str) else node.path
        parent = self.source.node(path.rpartition(".")[0]) if "." in path else None
        if parent is None or path.rpartition(".")[2] != name or name not in parent.keys:
            self.err(node, message)
            return
        line, column = parent.keys[name]
        self.problems.append(Problem(self.source.file, line, column, path, message))

    def named(self, node: Node, names: tuple[str, ...] | list[str]) -> str | None:
        """The name a scalar writes, if it is one of ``names``: a plain ``On`` or ``off`` is
        the name as written, though YAML reads it as a boolean."""
        if node.kind != "scalar":
            return None
        if isinstance(node.value, str):
            return node.value if node.value in names else None
        if isinstance(node.value, bool) and node.plain and node.text in names:
            return node.text
        return None

    def expression(
        self,
        node: Node | None,
        scope: Mapping[str, ex.VarInfo],
        what: str,
        want: ex.Type = "bool",
        functions: frozenset[str] = frozenset(),
    ) -> tuple[ex.Expr, str] | None:
        if node is None:
            return None
        if node.kind != "scalar" or node.value is None:
            self.err(node, f"{what} must be an expression, got {show(node)}")
            return None
        value = node.value
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, int | float):
            text = node.text or str(value)
        elif isinstance(value, str):
            text = value
        else:
            self.err(node, f"{what} must be an expression, got {show(node)}")
            return None
        try:
            tree = ex.parse(text)
            ex.check(tree, scope, want=want, functions=functions)
            self.divisions(tree)
        except ex.ExprError as exc:
            if not any(re.search(rf"\b{n}\b", text) for n in self.silenced):
                self.err(node, f"{what}: {exc.message} (in {text!r})", exc.offset)
            return None
        return tree, text

    def divisions(self, tree: ex.Expr) -> None:
        """A division by a constant that is zero (after ``--set``) is an error in the spec."""
        for node in ex.walk(tree):
            if (
                isinstance(node, ex.BinOp)
                and node.op == "/"
                and constant_value(node.right, self.parameter_values) == 0
            ):
                raise ex.ExprError("division by zero", node.offset)

    # ---------------------------------------------------------------- sections

    def build(self, root: Node, sha256: str) -> Spec | None:
        top = self.mapping(root, "a spec")
        if top is None:
            if root.kind != "mapping":
                return None
            top = {}
        self.keys(root, TOP_KEYS, "the spec")

        version = top.get("taskvet")
        if version is None:
            self.err("$", "missing key 'taskvet' (the format version: write 'taskvet: 1')")
        elif version.value != FORMAT_VERSION or isinstance(version.value, bool):
            self.err(
                version,
                f"unsupported format version {show(version)}; this taskvet reads 'taskvet: 1'",
            )

        name = self.string(top.get("name"), "name", required=True)
        if "name" not in top:
            self.err("$", "missing key 'name' (the task's name)")
        description = self.string(top.get("description"), "description") or ""

        period = self.period(top.get("period"))
        parameters = self.parameters(top.get("parameters"))
        self.parameter_values = {p.name: p.value for p in parameters.values()}
        declared = self.inputs(top.get("inputs"))
        if any(k in top for k in ("components", "variables", "environment", "choice")):
            got = read_components(self, root, top, parameters, declared)
        else:
            got = self.automaton(top, parameters, declared)
        inputs, outputs, timers, states, on_invalid, transitions, components, places, feeds = got

        constraints = self.constraints(top.get("constraints"), parameters)
        properties = self.listing(top.get("properties"), "properties")
        assumptions = self.listing(top.get("assumptions"), "assumptions")
        risks = self.listing(top.get("risks"), "risks")
        hazard_map = hazards(self, top.get("hazards"))
        requirement_map = requirements(self, top.get("requirements"), top.get("hazards"),
                                       hazard_map)
        risk = risk_matrix(self, top.get("risk"))
        self.unused_overrides(parameters)

        if self.problems or name is None or period is None or on_invalid is None:
            return None
        return Spec(
            name=name,
            description=description,
            period=period,
            parameters=MappingProxyType(parameters),
            inputs=MappingProxyType(inputs),
            timers=MappingProxyType(timers),
            outputs=MappingProxyType(outputs),
            states=MappingProxyType(states),
            on_invalid=on_invalid,
            transitions=tuple(transitions),
            constraints=tuple(constraints),
            properties=tuple(n.plain_value() for n in properties),
            assumptions=tuple(n.plain_value() for n in assumptions),
            risks=tuple(n.plain_value() for n in risks),
            hazards=MappingProxyType(hazard_map),
            requirements=MappingProxyType(requirement_map),
            risk=risk,
            file=self.source.file,
            sha256=sha256,
            source=self.source,
            components=components,
            places=MappingProxyType(dict(places)),
            feeds=MappingProxyType(dict(feeds)),
        )

    def automaton(
        self, top: dict[str, Node], parameters: Mapping[str, Parameter],
        inputs: Mapping[str, Input],
    ) -> Automaton:
        """The spec's one automaton: its outputs, timers, states and transitions."""
        outputs = self.outputs(top.get("outputs"))
        state_nodes = self.mapping(top.get("states"), "states")
        if "states" not in top:
            self.err("$", "missing key 'states'")
        for fed, node in self.fed.items():
            self.err(node.get("from") or node, f"input {fed}: 'from' names a component's "
                     "output; this spec has no components")
        state_names = tuple(
            k for k, v in (state_nodes or {}).items() if self.identifier(k, v, "state")
        )
        self.names_clash(parameters, inputs, outputs, top.get("timers"))

        base_scope = make_scope(state_names, parameters, inputs)
        timers = self.timers(top.get("timers"), base_scope)
        guard_scope = make_scope(state_names, parameters, inputs, timers)
        self.enum_values_clash(guard_scope, outputs)

        states = self.states(state_nodes, state_names, outputs, guard_scope)
        on_invalid = self.on_invalid(top.get("on_invalid"), state_names, states)
        transitions = self.transitions(top.get("transitions"), state_names, timers, guard_scope)
        return Automaton(inputs, outputs, timers, states, on_invalid, transitions, (), {}, {})

    def listing(self, node: Node | None, what: str) -> list[Node]:
        if node is None or node.value is None:
            return []
        if node.kind != "list":
            self.err(node, f"{what} must be a list, got {show(node)}")
            return []
        items: list[Node] = node.value
        return items

    def constraints(
        self, node: Node | None, parameters: Mapping[str, Parameter]
    ) -> list[tuple[ex.Expr, str]]:
        """``constraints: [EXPR]``: what the parameters must satisfy (``T_l < T_h``)."""
        scope = {p: ex.VarInfo("parameter", "num") for p in parameters}
        out = []
        for item in self.listing(node, "constraints"):
            got = self.expression(item, scope, "constraint")
            if got is not None:
                out.append(got)
        return out

    def period(self, node: Node | None) -> Fraction | None:
        if node is None:
            self.err("$", "missing key 'period' (the tick in seconds, e.g. 'period: 0.1')")
            return None
        value = self.number(node, "period")
        if value is not None and value <= 0:
            self.err(node, f"period must be positive, got {node.text}")
            return None
        return value

    def parameters(self, node: Node | None) -> dict[str, Parameter]:
        out: dict[str, Parameter] = {}
        for key, child in (self.mapping(node, "parameters") or {}).items():
            if not self.identifier(key, child, "parameter"):
                continue
            if key in self.overrides:
                text = self.overrides[key].strip()
                if _DECIMAL.match(text):
                    out[key] = Parameter(key, Fraction(text))
                    continue
                # Reported once; the spec's own value keeps the parameter defined, so that
                # every expression naming it is not reported as well.
                self.err(child, f"--set {key}={text}: the value must be a decimal number")
            value = self.number(child, f"parameter {key}")
            if value is not None:
                out[key] = Parameter(key, value)
            else:
                self.silenced.add(key)
        return out

    def unused_overrides(self, parameters: Mapping[str, Parameter]) -> None:
        for key, value in self.overrides.items():
            if key not in parameters:
                known = ", ".join(parameters) or "none"
                self.err(
                    "$.parameters",
                    f"--set {key}={value} names no parameter{did_you_mean(key, list(parameters))} "
                    f"(parameters: {known})",
                )

    def domain(
        self, node: Node, what: str, *, allow_default: bool
    ) -> tuple[Domain, Value | None] | None:
        spec = self.mapping(node, what)
        if spec is None:
            return None
        allowed = ("type", "values", "min", "max", "description") + (
            ("default",) if allow_default else ()
        )
        self.keys(node, allowed, what)
        type_node = spec.get("type")
        if type_node is None:
            self.err(node, f"{what} needs a type: enum, real or bool")
            return None
        kind = type_node.value
        domain: Domain
        if kind == "enum":
            domain_opt = self.enum_domain(spec.get("values"), node, what)
            if domain_opt is None:
                return None
            domain = domain_opt
            for extra in ("min", "max"):
                if extra in spec:
                    self.err(spec[extra], f"{what}: an enum has no {extra}")
        elif kind == "real":
            lo = self.bound(spec.get("min"), f"{what} min", -math.inf)
            hi = self.bound(spec.get("max"), f"{what} max", math.inf)
            if lo is None or hi is None:
                return None
            if not lo <= hi:
                self.err(spec["max"], f"{what}: max {hi} is below min {lo}")
                return None
            domain = RealDomain(lo, hi)
            if "values" in spec:
                self.err(spec["values"], f"{what}: a real has min and max, not values")
        elif kind == "bool":
            domain = BoolDomain()
            for extra in ("values", "min", "max"):
                if extra in spec:
                    self.err(spec[extra], f"{what}: a bool has no {extra}")
        else:
            self.err(type_node, f"{what}: unknown type {show(type_node)} (use enum, real or bool)")
            return None
        default: Value | None = None
        if "default" in spec:
            default = self.constant(spec["default"], domain, f"{what} default")
        return domain, default

    def bound(self, node: Node | None, what: str, absent: float) -> float | None:
        if node is None:
            return absent
        value = self.number(node, what)
        return None if value is None else float(value)

    def enum_domain(self, node: Node | None, parent: Node, what: str) -> EnumDomain | None:
        if node is None:
            self.err(parent, f"{what}: an enum needs 'values: [...]'")
            return None
        items = self.listing(node, f"{what} values")
        if not items:
            if node.kind == "list":
                self.err(node, f"{what}: an enum needs at least one value")
            return None
        values: list[str] = []
        for item in items:
            value = item.value
            if isinstance(value, bool):
                self.err(item, f"{what}: YAML read {item.text!r} as a boolean; quote it")
                continue
            if not isinstance(value, str) or not _IDENT.match(value):
                self.err(item, f"{what}: an enum value must be a plain name, got {show(item)}")
                continue
            if self.reserved(value, item, "enum value"):
                continue
            if value in values:
                self.err(item, f"{what}: duplicate value {value!r}")
                continue
            values.append(value)
        return EnumDomain(tuple(values)) if values else None

    def constant(self, node: Node, domain: Domain, what: str) -> Value | None:
        value = node.value
        if isinstance(domain, EnumDomain):
            name = self.named(node, domain.values)
            if name is not None:
                return name
            self.err(node, f"{what} must be one of {', '.join(domain.values)}, got {show(node)}")
        elif isinstance(domain, BoolDomain):
            if isinstance(value, bool):
                return value
            self.err(node, f"{what} must be true or false, got {show(node)}")
        else:
            number = self.number(node, what)
            if number is not None:
                as_float = float(number)
                if domain.min <= as_float <= domain.max:
                    return as_float
                self.err(node, f"{what} {node.text} is outside [{domain.min}, {domain.max}]")
        return None

    def inputs(self, node: Node | None) -> dict[str, Input]:
        out: dict[str, Input] = {}
        for key, child in (self.mapping(node, "inputs") or {}).items():
            if key == "t":
                self.err(child, "'t' is the sample time, not an input; remove it from inputs")
                continue
            if not self.identifier(key, child, "input"):
                continue
            if child.kind == "mapping" and child.get("from") is not None:
                self.fed[key] = child  # driven by a component's output: read with the components
                continue
            got = self.domain(child, f"input {key}", allow_default=True)
            if got is None:
                self.silenced.add(key)
                continue
            desc = child.get("description")
            out[key] = Input(key, got[0], got[1], self.string(desc, "description") or "")
        return out

    def outputs(self, node: Node | None) -> dict[str, Output]:
        out: dict[str, Output] = {}
        for key, child in (self.mapping(node, "outputs") or {}).items():
            if not self.identifier(key, child, "output"):
                continue
            got = self.domain(child, f"output {key}", allow_default=False)
            if got is None:
                self.silenced.add(key)
                continue
            desc = child.get("description")
            out[key] = Output(key, got[0], self.string(desc, "description") or "")
        return out

    def timers(self, node: Node | None, scope: Mapping[str, ex.VarInfo]) -> dict[str, Timer]:
        out: dict[str, Timer] = {}
        for key, child in (self.mapping(node, "timers") or {}).items():
            if not self.identifier(key, child, "timer"):
                continue
            self.silenced.add(key)  # until it is built
            spec = self.mapping(child, f"timer {key}")
            if spec is None:
                continue
            self.keys(child, ("while", "description"), f"timer {key}")
            if "while" not in spec:
                self.err(child, f"timer {key} needs 'while: EXPR' (the condition it counts)")
                continue
            got = self.expression(spec["while"], scope, f"timer {key} while")
            if got is not None:
                desc = self.string(spec.get("description"), "description") or ""
                out[key] = Timer(key, got[0], got[1], desc)
                self.silenced.discard(key)
        return out

    def names_clash(
        self,
        parameters: Mapping[str, Parameter],
        inputs: Mapping[str, Input],
        outputs: Mapping[str, Output],
        timers: Node | None,
    ) -> None:
        seen: dict[str, str] = {}
        groups: list[tuple[str, str, list[str]]] = [
            ("parameter", "$.parameters", list(parameters)),
            ("input", "$.inputs", list(inputs)),
            ("output", "$.outputs", list(outputs)),
            ("timer", "$.timers", [k for k, _ in (timers.items() if timers else [])]),
        ]
        for kind, base, keys in groups:
            for key in keys:
                if key in seen:
                    self.err(
                        f"{base}.{key}",
                        f"{kind} {key!r} has the same name as the {seen[key]} {key!r}; "
                        "names of parameters, inputs, outputs and timers must differ",
                    )
                else:
                    seen[key] = kind

    def enum_values_clash(
        self, scope: Mapping[str, ex.VarInfo], outputs: Mapping[str, Output]
    ) -> None:
        domains: list[tuple[str, EnumDomain]] = []
        for name, info in scope.items():
            if info.kind == "input" and isinstance(info.type, ex.EnumType):
                domains.append((f"$.inputs.{name}.values", EnumDomain(info.type.values)))
        for out in outputs.values():
            if isinstance(out.domain, EnumDomain):
                domains.append((f"$.outputs.{out.name}.values", out.domain))
        variables = set(scope) | set(outputs)
        for path, domain in domains:
            for value in domain.values:
                if value in variables:
                    self.err(
                        path, f"enum value {value!r} is also the name of a variable; rename one"
                    )

    def states(
        self,
        nodes: dict[str, Node] | None,
        names: tuple[str, ...],
        outputs: Mapping[str, Output],
        scope: Mapping[str, ex.VarInfo],
    ) -> dict[str, State]:
        out: dict[str, State] = {}
        if nodes is None:
            return out
        initial: list[str] = []
        for key in names:
            child = nodes[key]
            spec = self.mapping(child, f"state {key}")
            if spec is None:
                continue
            self.keys(child, ("initial", "final", "outputs", "description"), f"state {key}")
            flags = {}
            for flag in ("initial", "final"):
                flag_node = spec.get(flag)
                flags[flag] = False
                if flag_node is not None:
                    if isinstance(flag_node.value, bool):
                        flags[flag] = flag_node.value
                    else:
                        self.err(flag_node, f"state {key} {flag} must be true or false")
            if flags["initial"]:
                initial.append(key)
            values = self.state_outputs(
                key, child, spec.get("outputs"), outputs, scope, is_initial=flags["initial"]
            )
            desc = self.string(spec.get("description"), "description") or ""
            out[key] = State(key, MappingProxyType(values), flags["initial"], flags["final"], desc)
        # A state skipped for its reserved name was reported; it may be the initial one.
        skipped = [nodes[k] for k in nodes if k not in names]
        if not initial and names and not any(
            getattr(n.get("initial"), "value", None) is True for n in skipped
        ):
            self.err(f"{self.base}.states",
                     "no initial state; mark exactly one state with 'initial: true'")
        for extra in initial[1:]:
            self.err(
                f"{self.base}.states.{extra}.initial",
                f"more than one initial state ({', '.join(initial)}); exactly one is allowed",
            )
        if not nodes:
            self.err(f"{self.base}.states", "a spec needs at least one state")
        return out

    def state_outputs(
        self,
        state: str,
        parent: Node,
        node: Node | None,
        outputs: Mapping[str, Output],
        scope: Mapping[str, ex.VarInfo],
        *,
        is_initial: bool,
    ) -> dict[str, OutputValue]:
        given = self.mapping(node, f"state {state} outputs") or {}
        values: dict[str, OutputValue] = {}
        for key, child in given.items():
            if key not in outputs:
                if key not in self.silenced:
                    self.err(child, f"state {state} sets unknown output {key!r}"
                             f"{did_you_mean(key, list(outputs))}")
                continue
            got = self.output_value(child, outputs[key], scope, f"state {state} output {key}")
            if got is None:
                continue
            if is_initial and not isinstance(got, str | float | bool):
                self.err(
                    child,
                    f"the initial state {state} must give output {key} a constant: "
                    "it is the output before the first tick, with no sample to read",
                )
                continue
            values[key] = got
        missing = [k for k in outputs if k not in given]
        if missing:
            where = node if node is not None else parent
            self.err(
                where,
                f"state {state} gives no value to output"
                f"{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                "(each state gives every output a constant, an expression or hold)",
            )
        return values

    def output_value(
        self, node: Node, output: Output, scope: Mapping[str, ex.VarInfo], what: str
    ) -> OutputValue | None:
        value = node.value
        if isinstance(value, str) and value.strip() == "hold":
            return Hold()
        domain = output.domain
        if isinstance(value, bool) or (
            isinstance(value, int | float) and isinstance(domain, RealDomain)
        ):
            return self.constant(node, domain, what)
        if isinstance(domain, EnumDomain) and self.named(node, domain.values) is not None:
            return self.named(node, domain.values)
        got = self.expression(node, scope, what, want=type_of(output.name, domain))
        if got is None:
            return None
        if isinstance(domain, RealDomain):
            constant = constant_value(got[0], self.parameter_values)
            if constant is not None:  # numbers and parameters only: a constant output
                if not domain.min <= float(constant) <= domain.max:
                    self.err(
                        node, f"{what} = {float(constant)} is outside [{domain.min}, {domain.max}]"
                    )
                    return None
                return float(constant)
        return got[0]

    def on_invalid(
        self, node: Node | None, names: tuple[str, ...], states: Mapping[str, State]
    ) -> str | None:
        if node is None:
            self.err(
                self.base,
                "missing key 'on_invalid': name the state an invalid sample enters "
                "(e.g. 'on_invalid: ERR'); a supervisor must fail safe",
            )
            return None
        name = self.named(node, names)
        if name is None:
            written = self.string(node, "on_invalid")
            if written is not None and written not in self.silenced:
                self.err(node, f"on_invalid names unknown state {written!r}"
                         f"{did_you_mean(written, names)}")
            return None
        state = states.get(name)
        if state is not None:
            for out_name, value in state.outputs.items():
                if not isinstance(value, str | float | bool | Hold):
                    self.err(
                        f"{self.base}.states.{name}.outputs.{out_name}",
                        f"the on_invalid state {name} must give output {out_name} a constant "
                        "or hold: an invalid sample has no inputs to compute it from",
                    )
        return name

    def transitions(
        self,
        node: Node | None,
        states: tuple[str, ...],
        timers: Mapping[str, Timer],
        scope: Mapping[str, ex.VarInfo],
        *,
        component: bool = False,
    ) -> list[Transition]:
        out: list[Transition] = []
        names_seen: dict[str, int] = {}
        allowed = ("from", "to", "when", "reset", "name", "description", "except") + (
            ("set",) if component else ()
        )
        for index, child in enumerate(self.listing(node, "transitions")):
            spec = self.mapping(child, f"transition {index}")
            if spec is None:
                continue
            self.keys(child, allowed, f"transition {index}")
            sources = self.sources(spec, child, states, index)
            target = None
            to = spec.get("to")
            if to is None:
                self.err(child, f"transition {index} needs 'to: STATE'")
            else:
                target = self.named(to, states)
                written = self.string(to, "to") if target is None else None
                if written is not None and written not in self.silenced:
                    self.err(to, f"unknown target state {written!r}"
                             f"{did_you_mean(written, states)}")
            when = spec.get("when")
            guard = None
            if when is None:
                self.err(
                    child,
                    f"transition {index} needs 'when: EXPR' (write 'when: true' "
                    "for an unconditional one)",
                )
            else:
                guard = self.expression(
                    when, scope, "when", functions=frozenset({"prev"}) if component else frozenset()
                )
            reset = self.resets(spec.get("reset"), timers)
            name = f"t{index}"
            if "name" in spec:
                given = self.string(spec["name"], "name", required=True)
                if given is not None and not self.reserved(given, spec["name"], "transition"):
                    if given in names_seen:
                        self.err(
                            spec["name"],
                            f"duplicate transition name {given!r} "
                            f"(also transition {names_seen[given]})",
                        )
                    name = given
            names_seen.setdefault(name, index)
            desc = self.string(spec.get("description"), "description") or ""
            if (
                sources is not None
                and target is not None
                and guard is not None
                and reset is not None
            ):
                out.append(
                    Transition(index, name, sources, target, guard[0], guard[1], reset, desc)
                )
        if node is None:
            self.err(self.base, "missing key 'transitions' (write 'transitions: []' for none)")
        return out

    def sources(
        self, spec: dict[str, Node], parent: Node, states: tuple[str, ...], index: int
    ) -> tuple[str, ...] | None:
        node = spec.get("from")
        if node is None:
            self.err(parent, f"transition {index} needs 'from: STATE | [STATES] | any'")
            return None
        except_node = spec.get("except")
        if node.value == "any":
            excluded: list[str] = []
            if except_node is not None:
                names = self.state_list(except_node, states, "except")
                if names is None:
                    return None
                excluded = names
            return tuple(s for s in states if s not in excluded)
        if except_node is not None:
            self.err(except_node, "'except' goes with 'from: any' only")
        if node.kind == "list":
            names = self.state_list(node, states, "from")
            if names is None:
                return None
            if not names:
                self.err(node, "from: an empty list matches no state")
                return None
            return tuple(s for s in states if s in names)
        names = self.state_list(node, states, "from")
        return None if names is None else tuple(names)

    def state_list(self, node: Node, states: tuple[str, ...], what: str) -> list[str] | None:
        items = node.value if node.kind == "list" else [node]
        names: list[str] = []
        ok = True
        for item in items:
            name = self.named(item, states)
            if name is None:
                ok = False
                if item.kind != "scalar" or not isinstance(item.value, str):
                    self.err(item, f"{what} must name states, got {show(item)}")
                elif item.value not in self.silenced:
                    self.err(item, f"{what} names unknown state {item.value!r}"
                             f"{did_you_mean(item.value, states)}")
            elif name in names:
                self.err(item, f"{what} names state {name!r} twice")
                ok = False
            else:
                names.append(name)
        return names if ok else None

    def resets(self, node: Node | None, timers: Mapping[str, Timer]) -> tuple[str, ...] | None:
        if node is None:
            return ()
        items = node.value if node.kind == "list" else [node]
        names: list[str] = []
        ok = True
        for item in items:
            if not isinstance(item.value, str) or item.value not in timers:
                if item.value not in self.silenced:
                    self.err(
                        item,
                        f"reset names unknown timer {show(item)}"
                        f"{did_you_mean(str(item.value), list(timers))}",
                    )
                ok = False
            elif item.value not in names:
                names.append(item.value)
        return tuple(names) if ok else None
