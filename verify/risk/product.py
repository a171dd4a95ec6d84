"""The product DTMC: the supervisor's exact abstraction × the perception error model × the
task model.

A state of the product is ``(configuration, pair, truth, at_goal)`` after a tick:
the abstraction's configuration (state, timer counts, remembered outputs), the perception
pair ``(read action, alpha class)`` of that tick, the true action and its dwell phase, and
whether the arm is at its goal. One tick, from such a state:

1. the truth moves on (its phase completes with the task model's ``leave`` probability; after
   the last phase the next segment's action is drawn);
2. the network reads the new tick: the next pair from the error model's chain of the new true
   action, conditioned on the previous pair (the first tick from ``initial``);
3. ``at_goal``: while the previous state moves the arm (speed > 0) towards a goal it has not
   reached, it arrives with the task model's per-tick ``arrival`` probability for that goal;
   a change of goal forgets the arrival;
4. ``user``: in a state that waits for an acknowledgement (ERR) the surgeon gives it with
   probability ``ack``, in a state that asks for the next action (UI) they answer with the true
   action with probability ``answer``; otherwise the console is idle (``none``). Which states
   these are comes from the guards (:func:`automaton.analysis.console`), never from names;
5. the supervisor takes the abstraction's edge for the input class of (read, alpha class,
   at_goal, user, truth).

The task ends (one absorbing state) when the supervisor enters a final state. Each edge
carries the values of the risk atoms on its tick (bits), so probabilistic properties are
reachability questions over edges.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from automaton import Spec, UnsupportedSpecError, compile
from automaton import expr as ex
from automaton.analysis import console, reads, region_of, through_timers, values_compared
from automaton.model import EnumDomain, Input
from verify.check.abstraction import INVALID, Abstraction, build
from verify.logic.propcode import PropertyCodegen
from verify.risk.errormodel import ErrorModel, TaskModel
from verify.risk.solve import Transitions

__all__ = ["BUILTIN_ATOMS", "TRUTH", "Product", "build_product", "with_truth"]

BUILTIN_ATOMS = ("tick", "ui_entry", "misread")
"""Atoms of every tick that are not expressions: ``tick`` (every tick), ``ui_entry`` (the
supervisor enters a state that asks the surgeon for the next action: UI), ``misread`` (it takes
a transition whose guard reads ``action`` while the read action differs from the true one, and
neither leaves nor enters a state that waits for the surgeon: UI or ERR; stopping to ask on a
misreading is what the supervisor should do, and the closed loop counts the same)."""

AtomSpec = ex.Expr | str

TRUTH = "truth"
"""The name under which risk expressions read the true action."""

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


def with_truth(spec: Spec, actions: Sequence[str]) -> Spec:
    """``spec`` with the true action as one more input that no guard reads."""
    if TRUTH in spec.inputs:
        raise UnsupportedSpecError(
            f"the spec has an input named {TRUTH!r}; risk analysis names the true action so"
        )
    truth = Input(TRUTH, EnumDomain(tuple(actions)), None, "the true action (risk model)")
    return dataclasses.replace(spec, inputs={**spec.inputs, TRUTH: truth})


@dataclasses.dataclass(frozen=True)
class Product:
    """The product chain: one entry per transition (state 0 is the start, ``done`` the
    absorbing end of the task), and per transition the bits of the atoms its tick satisfies
    (bit ``r`` for ``atoms[r]``)."""

    chain: Transitions
    bits: IntArray
    classes: IntArray  # per transition: the abstraction's input class of its tick (-1: none)
    done: int
    states: tuple[tuple[int, int, int, int], ...]  # (configuration, pair, truth, at_goal)
    abstraction: Abstraction
    atoms: tuple[str, ...]

    @property
    def n_states(self) -> int:
        return self.chain.n

    @property
    def n_transitions(self) -> int:
        return int(self.chain.source.size)

    def holds(self, atom: int) -> npt.NDArray[np.bool_]:
        """Per transition: whether its tick satisfies ``atoms[atom]``."""
        holds: npt.NDArray[np.bool_] = (self.bits >> atom) & 1 == 1
        return holds


class _Truth:
    """The task model's truth chain over (action, k) states: k < phases[a] the phases of the
    segment's body, then one state per tick of the countdown (k = phases[a] + j is ``tau`` =
    K - j ticks before the end). ``row[t]`` is the perception row of truth state ``t``: the
    action's body rows, or its countdown tick's."""

    def __init__(self, model: ErrorModel) -> None:
        task = model.task
        n_actions, k_end = len(model.actions), task.ending
        self.states = [
            (a, k) for a in range(n_actions) for k in range(task.phases[a] + k_end)
        ]
        self.index = {s: i for i, s in enumerate(self.states)}
        self.action = np.array([a for a, _ in self.states], dtype=np.int64)
        # countdown state k is tau = phases + K - k ticks before the end: row A + a K + tau - 1
        self.row = np.array(
            [
                a if k < task.phases[a] else n_actions + a * k_end + task.phases[a] + k_end - k - 1
                for a, k in self.states
            ],
            dtype=np.int64,
        )
        self.successors: list[list[tuple[int, float]]] = []
        for a, k in self.states:
            out: dict[int, float] = {}
            if k < task.phases[a]:
                leave = task.leave[a]
                if leave < 1.0:
                    out[self.index[(a, k)]] = 1.0 - leave
                if k + 1 < task.phases[a] + k_end:
                    self._add(out, [(self.index[(a, k + 1)], leave)])
                else:
                    self._add(out, self._entries(task, a, leave))
            elif k + 1 < task.phases[a] + k_end:
                out[self.index[(a, k + 1)]] = 1.0
            else:
                self._add(out, self._entries(task, a, 1.0))
            self.successors.append([(j, p) for j, p in out.items() if p > 0])

    @staticmethod
    def _add(out: dict[int, float], items: Sequence[tuple[int, float]]) -> None:
        for j, p in items:
            out[j] = out.get(j, 0.0) + p

    def _entries(self, task: TaskModel, a: int, mass: float) -> list[tuple[int, float]]:
        """Where the next segment starts after one of ``a`` ends: its body, or inside its
        countdown when it lasts no more than the countdown."""
        entries = []
        for b, pb in enumerate(task.next_action[a]):
            if pb <= 0:
                continue
            short = task.short[b] if task.ending else ()
            entries.append((self.index[(b, 0)], mass * pb * (1.0 - sum(short))))
            for tau, ps in enumerate(short, start=1):
                k = task.phases[b] + task.ending - tau
                entries.append((self.index[(b, k)], mass * pb * ps))
        return entries


def build_product(
    spec: Spec, model: ErrorModel, atoms: Sequence[AtomSpec], atom_texts: Sequence[str]
) -> Product:
    """The product chain of ``spec`` with ``model``; ``atoms`` (expressions over the spec's
    names and ``truth``, or names of :data:`BUILTIN_ATOMS`) are evaluated on every
    transition."""
    return _ProductBuilder(spec, model, atoms, atom_texts).build()


class _ProductBuilder:
    def __init__(
        self, spec: Spec, model: ErrorModel, atoms: Sequence[AtomSpec], atom_texts: Sequence[str]
    ) -> None:
        if "action" not in spec.inputs or "alpha" not in spec.inputs:
            raise UnsupportedSpecError(
                "risk analysis needs the perception inputs 'action' (enum) and 'alpha' (real)"
            )
        self.spec = aug = with_truth(spec, model.actions)
        self.model = model
        self.sup = compile(aug)
        exprs = [e for e in atoms if not isinstance(e, str)]
        exprs.append(ex.parse(f"action != {TRUTH}"))  # keeps misreads apart (``misread``)
        self.a = build(self.sup, [_Atoms(exprs)])
        self.atom_texts = tuple(atom_texts)
        self.truth = _Truth(model)
        self._check_alignment()
        self.final = {aug.state_names.index(n) for n, s in aug.states.items() if s.final}
        self.goal_index = list(aug.outputs).index("goal") if "goal" in aug.outputs else None
        self.speed_index = list(aug.outputs).index("speed") if "speed" in aug.outputs else None
        self.misread_transitions: set[int] = set()
        self.console = console(aug, "user", model.actions)
        self._class_tables()
        self._edge_atoms(atoms)

    # ------------------------------------------------------------------ set-up

    def _check_alignment(self) -> None:
        alpha = next(p for p in self.a.inputs if p.name == "alpha")
        missing = [c for c in alpha.cuts if c not in self.model.alpha_cuts]
        if missing:
            raise UnsupportedSpecError(
                f"the error model's alpha classes (cuts {list(self.model.alpha_cuts)}) do not "
                f"resolve the spec's comparison of alpha at {missing[0]!r}; refit the model "
                "for this spec (taskvet risk fit MODEL --spec SPEC)"
            )
        unknown = set(self.model.actions) - set(self.spec.inputs["action"].domain.values)  # type: ignore[union-attr]
        if unknown:
            raise UnsupportedSpecError(
                f"the error model reads actions the spec does not know: {sorted(unknown)}"
            )

    def _class_tables(self) -> None:
        """``class_of[g, u, a, p]``: the abstraction's input class for at_goal ``g``, user
        choice ``u`` (:attr:`user_values`; the last one is the true action), true action ``a``
        and pair ``p``."""
        m, parts = self.model, {p.name: p for p in self.a.inputs}
        order = [p.name for p in self.a.inputs]
        sizes = [p.size for p in self.a.inputs]
        strides = [int(np.prod(sizes[k + 1 :])) for k in range(len(sizes))]
        n_actions = len(m.actions)
        con = self.console
        fixed = [con.idle, *dict.fromkeys(con.acks.values())] if con is not None else ["none"]
        self.user_values = fixed
        n_user = len(fixed) + 1
        self.class_of = np.zeros((2, n_user, n_actions, m.n_pairs), dtype=np.int64)
        for g in (0, 1):
            for u in range(n_user):
                for a in range(n_actions):
                    for p in range(m.n_pairs):
                        read, k = divmod(p, m.n_classes)
                        values = {
                            "action": m.actions[read],
                            "alpha": m.representative_alpha(k),
                            "at_goal": bool(g),
                            "user": fixed[u] if u < len(fixed) else m.actions[a],
                            "truth": m.actions[a],
                        }
                        cls = 0
                        for name, stride in zip(order, strides, strict=True):
                            value = values.get(name, self.spec.inputs[name].default)
                            cls += region_of(parts[name], value) * stride
                        self.class_of[g, u, a, p] = cls

    def _edge_atoms(self, atoms: Sequence[AtomSpec]) -> None:
        """Per configuration, per edge: its target and its atom bits."""
        gen = PropertyCodegen(self.spec)
        fns = [self._builtin(e) if isinstance(e, str) else gen.property_function(e) for e in atoms]
        a = self.a
        self.edge_target: list[IntArray] = []
        self.edge_bits: list[IntArray] = []
        for i, edges in enumerate(a.edges):
            pre = a.configs[i]
            targets, bits = [], []
            for e in edges:
                post = a.configs[e.target]
                inputs = {} if e.cls == INVALID else a.representatives[e.cls]
                args = (inputs, post.state, e.outputs, post.counts, pre.state, pre.memory,
                        pre.counts, e.cls == INVALID)
                targets.append(e.target)
                misread = (
                    e.cls != INVALID
                    and e.transition in self.misread_transitions
                    and self._misread_move(pre.state, post.state, inputs)
                )
                bits.append(
                    sum(1 << r for r, f in enumerate(fns) if (misread if f is None else f(*args)))
                )
            self.edge_target.append(np.array(targets, dtype=np.int64))
            self.edge_bits.append(np.array(bits, dtype=np.int64))

    def _misread_move(self, source: int, target: int, inputs: Mapping[str, Any]) -> bool:
        read, truth = inputs.get("action"), inputs.get(TRUTH)
        if self.console is None:
            return read != truth
        names = self.spec.state_names
        return self.console.misread_move(names[source], names[target], read, truth)

    def _builtin(self, name: str) -> Any:
        spec = self.spec
        asks = {spec.state_names.index(n) for n in self.console.asks} if self.console else set()
        reads_action = {
            k for k, tr in enumerate(spec.transitions) if reads(spec, tr.when, "action")
        }
        if name == "tick":
            return lambda *args: True
        if name == "ui_entry":
            return lambda i, s, o, c, ps, po, pc, inv: s in asks and ps not in asks
        if name == "misread":
            self.misread_transitions = reads_action
            return None  # needs the edge's transition: see _edge_atoms
        raise UnsupportedSpecError(f"unknown built-in atom {name!r}")

    # ------------------------------------------------------------------ one tick

    def _config_tables(self) -> None:
        """Per configuration: its state, goal (an index), whether its state moves the arm, and
        its edges (targets, atom bits) padded into rectangles for gathering."""
        a, spec = self.a, self.spec
        n_cfg = len(a.configs)
        self.cfg_state = np.array([c.state for c in a.configs], dtype=np.int64)
        goals: dict[Any, int] = {}
        self.cfg_goal = np.zeros(n_cfg, dtype=np.int64)
        self.goal_name: list[str] = []
        outputs = list(spec.outputs)
        for i, cfg in enumerate(a.configs):
            name = spec.state_names[cfg.state]
            value: Any = None
            if self.goal_index is not None:
                value = spec.states[name].outputs[outputs[self.goal_index]]
                if not isinstance(value, str):
                    value = cfg.memory[self.goal_index]
            if value not in goals:
                goals[value] = len(goals)
                self.goal_name.append(str(value))
            self.cfg_goal[i] = goals[value]
        self.state_moves = np.array(
            [
                self.speed_index is not None
                and spec.states[n].outputs[outputs[self.speed_index]] not in (0, 0.0)
                for n in spec.state_names
            ],
            dtype=bool,
        )
        width = max(len(e) for e in a.edges)
        self.edge_target2 = np.zeros((n_cfg, width), dtype=np.int64)
        self.edge_bits2 = np.zeros((n_cfg, width), dtype=np.int64)
        for i in range(n_cfg):
            k = len(a.edges[i])
            self.edge_target2[i, :k] = self.edge_target[i]
            self.edge_bits2[i, :k] = self.edge_bits[i]
        self.edge_of_class2 = np.stack([np.asarray(e, dtype=np.int64) for e in a.edge_of_class])

    def _options(self) -> tuple[Any, Any, Any, Any]:
        """Per supervisor state: the user choices (indices of :attr:`user_values`, or one past
        them for the true action) and their
        probabilities; per (goal, stored at_goal, moving): the at_goal choices."""
        n_states = len(self.spec.state_names)
        users = np.zeros((n_states, 2), dtype=np.int64)
        user_p = np.zeros((n_states, 2))
        for st in range(n_states):
            for k, (u, pu) in enumerate(self._users(st)):
                users[st, k], user_p[st, k] = u, pu
        n_goals = len(self.goal_name)
        arrive = np.zeros((n_goals, 2, 2, 2), dtype=np.int64)
        arrive_p = np.zeros((n_goals, 2, 2, 2))
        for goal in range(n_goals):
            for g in (0, 1):
                for moving in (0, 1):
                    choices = self._arrivals(self.goal_name[goal], bool(moving), g)
                    for k, (g2, pg) in enumerate(choices):
                        arrive[goal, g, moving, k], arrive_p[goal, g, moving, k] = g2, pg
        return users, user_p, arrive, arrive_p

    def build(self) -> Product:
        """Breadth-first, one frontier at a time, every tick of every state at once."""
        self._config_tables()
        m, truth = self.model, self.truth
        n_pairs, n_truth = m.n_pairs, len(truth.states)
        users, user_p, arrive, arrive_p = self._options()
        width = max(len(x) for x in truth.successors)
        t_next = np.zeros((n_truth, width), dtype=np.int64)
        t_prob = np.zeros((n_truth, width))
        for t, succ in enumerate(truth.successors):
            for k, (t2, pt) in enumerate(succ):
                t_next[t, k], t_prob[t, k] = t2, pt
        # waiting: an action the supervisor waits for does not end; its body's last phase does
        # not enter the countdown, and a countdown (a short segment starts inside it) stays
        # on its last tick
        t_wait, p_wait = t_next.copy(), t_prob.copy()
        for t, (a, k) in enumerate(truth.states):
            if k in (m.task.phases[a] - 1, m.task.phases[a] + m.task.ending - 1):
                t_wait[t], p_wait[t] = 0, 0.0
                t_wait[t, 0], p_wait[t, 0] = t, 1.0
        self.awaits = self._awaited() if m.task.waits else None
        self.t_wait, self.p_wait = t_wait, p_wait
        body = m.transition
        if m.ending_transition is not None:
            body = np.concatenate([body, m.ending_transition.reshape(-1, *body.shape[1:])])
        start = m.initial[np.concatenate([np.arange(len(m.actions)),
                                          np.repeat(np.arange(len(m.actions)), m.ending)])]
        rows = np.concatenate([body, start[:, None, :]], axis=1)  # start pair last
        final = np.array([s in self.final for s in range(len(self.spec.state_names))])
        shape = (len(self.a.configs), n_pairs + 1, n_truth, 2)
        index = np.full(int(np.prod(shape)), -1, dtype=np.int64)
        first = np.ravel_multi_index((0, n_pairs, truth.index[(0, 0)], 0), shape)
        index[first] = 0
        keys = [np.array([first], dtype=np.int64)]
        parts: list[tuple[Any, ...]] = []
        frontier = keys[0]
        n_states = 1
        while frontier.size:
            step = self._tick(frontier, shape, (t_next, t_prob), rows, (users, user_p),
                              (arrive, arrive_p), final)
            src_key, dst_key, prob, bits, cls, ended = step
            fresh = np.unique(dst_key[(~ended) & (index[np.where(ended, 0, dst_key)] < 0)])
            index[fresh] = np.arange(n_states, n_states + fresh.size)
            n_states += fresh.size
            keys.append(fresh)
            parts.append((index[src_key], np.where(ended, -1, index[np.where(ended, 0, dst_key)]),
                          prob, bits, cls))
            frontier = fresh
        done = n_states
        src = np.concatenate([p[0] for p in parts] + [np.array([done])])
        dst = np.concatenate([p[1] for p in parts] + [np.array([done])])
        dst[dst == -1] = done
        all_keys = np.concatenate(keys)
        states = tuple(
            tuple(int(x) for x in np.unravel_index(int(k), shape)) for k in all_keys
        )
        weights = np.concatenate([p[2] for p in parts] + [np.array([1.0])])
        return Product(
            chain=Transitions(done + 1, src, dst, weights),
            bits=np.concatenate([p[3] for p in parts] + [np.array([0])]),
            classes=np.concatenate([p[4] for p in parts] + [np.array([-1])]),
            done=done,
            states=states,  # type: ignore[arg-type]
            abstraction=self.a,
            atoms=self.atom_texts,
        )

    def _tick(
        self,
        frontier: Any,
        shape: tuple[int, ...],
        truth_step: tuple[Any, Any],
        rows: Any,
        user_options: tuple[Any, Any],
        arrival_options: tuple[Any, Any],
        final: Any,
    ) -> tuple[Any, ...]:
        """Every transition out of the ``frontier`` states (keys into ``shape``)."""
        t_next, t_prob = truth_step
        users, user_p = user_options
        arrive, arrive_p = arrival_options
        c, p, t, g = np.unravel_index(frontier, shape)
        state = self.cfg_state[c]
        goal = self.cfg_goal[c]
        moving = self.state_moves[state].astype(np.int64)
        n_pairs = self.model.n_pairs
        # axes: frontier, truth successor, user choice, arrival choice, next pair
        if self.awaits is not None:
            waiting = self.awaits[state, self.truth.action[t]][:, None]
            t2 = np.where(waiting, self.t_wait[t], t_next[t])[:, :, None, None, None]
            pt = np.where(waiting, self.p_wait[t], t_prob[t])[:, :, None, None, None]
        else:
            t2 = t_next[t][:, :, None, None, None]
            pt = t_prob[t][:, :, None, None, None]
        u = users[state][:, None, :, None, None]
        pu = user_p[state][:, None, :, None, None]
        g2 = arrive[goal, g, moving][:, None, None, :, None]
        pg = arrive_p[goal, g, moving][:, None, None, :, None]
        a2 = self.truth.action[t2]
        pairs = np.arange(n_pairs)[None, None, None, None, :]
        pp = rows[self.truth.row[t2], p[:, None, None, None, None], pairs]
        prob = pt * pu * pg * pp
        full = np.broadcast_shapes(prob.shape, (1, 1, 1, 1, n_pairs))
        keep = np.broadcast_to(prob, full) > 0

        def pick(x: Any) -> Any:
            return np.broadcast_to(x, full)[keep]

        src = pick(frontier[:, None, None, None, None])
        cfg = pick(c[:, None, None, None, None])
        st = pick(state[:, None, None, None, None])
        t2k, uk, g2k, a2k = pick(t2), pick(u), pick(g2), pick(a2)
        pk = pick(pairs)
        cls = self.class_of[g2k, uk, a2k, pk]
        position = self.edge_of_class2[st, cls]
        c2 = self.edge_target2[cfg, position]
        bits = self.edge_bits2[cfg, position]
        ended = final[self.cfg_state[c2]]
        g_after = np.where(self.cfg_goal[c2] == self.cfg_goal[cfg], g2k, 0)
        dst = np.ravel_multi_index((c2, pk, t2k, g_after), shape)
        return src, dst, pick(prob), bits, cls, ended

    def _awaited(self) -> Any:
        """``awaits[state, action]``: the state has a transition whose guard compares the input
        ``action`` with that action there, directly or through a timer (the supervisor waits
        for it)."""
        spec, m = self.spec, self.model
        out = np.zeros((len(spec.state_names), len(m.actions)), dtype=bool)
        for tr in spec.transitions:
            for source in tr.sources:
                named = {
                    v
                    for e in through_timers(spec, tr.when, source)
                    for v in values_compared(e, "action")
                }
                for name in named & set(m.actions):
                    out[spec.state_names.index(source), m.actions.index(name)] = True
        return out

    def _users(self, state: int) -> list[tuple[int, float]]:
        task, con = self.model.task, self.console
        if con is None:
            return [(0, 1.0)]
        name = self.spec.state_names[state]
        if name in con.acks and task.ack > 0:
            k = self.user_values.index(con.acks[name])
            return [(k, task.ack), (0, 1.0 - task.ack)] if task.ack < 1 else [(k, 1.0)]
        if name in con.asks and task.answer > 0:
            k = len(self.user_values)
            return [(k, task.answer), (0, 1.0 - task.answer)] if task.answer < 1 else [(k, 1.0)]
        return [(0, 1.0)]

    def _arrivals(self, goal: str, moving: bool, g: int) -> list[tuple[int, float]]:
        if g or not moving or "at_goal" not in self.spec.inputs:
            return [(g, 1.0)]
        q = self.model.task.arrival.get(goal, 0.0)
        if q <= 0:
            return [(0, 1.0)]
        if q >= 1:
            return [(1, 1.0)]
        return [(1, q), (0, 1.0 - q)]


class _Atoms:
    """Stands for the risk atoms as one 'property' of the abstraction, so that its classes
    keep apart every input that an atom tells apart."""

    def __init__(self, atoms: Sequence[ex.Expr]) -> None:
        self.parts = {str(k): e for k, e in enumerate(atoms)}
        self.formula = None


def alpha_cuts(spec: Spec, actions: Sequence[str], atoms: Sequence[AtomSpec]) -> tuple[float, ...]:
    """The cut points of alpha in the abstraction that the product uses: the classes an error
    model for ``spec`` must resolve."""
    aug = with_truth(spec, actions)
    exprs = [e for e in atoms if not isinstance(e, str)]
    exprs.append(ex.parse(f"action != {TRUTH}"))
    a = build(compile(aug), [_Atoms(exprs)])
    return next(p.cuts for p in a.inputs if p.name == "alpha")
