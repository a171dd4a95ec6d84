"""The transition rule over finitely many classes: what the batch runner and the abstraction share.

:class:`RuleTables` evaluates the supervisor's generated rule (:class:`TransitionRule`) once
per (state, timer region, input class), on each class's representative, and then advances
whole arrays of configurations at once. A configuration here is a state and the timers'
counts, saturated where no comparison tells them apart.
"""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

import numpy as np

from . import expr as ex
from ._regions import InputPartition, TimerPartition
from ._rule import TransitionRule


def strides(sizes: list[int]) -> list[int]:
    """Mixed-radix strides, the last size varying fastest."""
    out = []
    acc = 1
    for size in reversed(sizes):
        out.append(acc)
        acc *= size
    return list(reversed(out))


def representatives(inputs: tuple[InputPartition, ...]) -> list[dict[str, Any]]:
    """One input mapping per class, in mixed radix over the inputs (spec order)."""
    reps: list[dict[str, Any]] = [{}]
    for part in inputs:
        reps = [{**r, part.name: v} for r in reps for v in part.representatives]
    return reps


class RuleTables:
    """The rule's targets, resets and transitions per (state, timer region, input class).

    With ``like`` (the tables of another rule over the same partitions and timers, such as a
    mutant's original), only the states in ``fresh`` are evaluated: every other state's rows
    are copied from ``like``, its transitions renumbered by name. That is exact when the two
    rules try the same transitions, in the same order, from each state outside ``fresh``.
    """

    def __init__(
        self,
        rule: TransitionRule,
        inputs: tuple[InputPartition, ...],
        timers: tuple[TimerPartition, ...],
        *,
        like: RuleTables | None = None,
        fresh: Collection[int] = (),
    ) -> None:
        self.rule = rule
        self.inputs = inputs
        self.timers = timers
        self.reps = representatives(inputs)
        self.class_strides = strides([p.size for p in inputs])
        n_states, n_classes, n_timers = len(rule.state_names), len(self.reps), len(timers)
        self.n_classes = n_classes
        self.sat = np.array([t.saturation for t in timers], dtype=np.int64)
        self.count_strides = np.array(strides([t.saturation + 1 for t in timers]), dtype=np.int64)
        self.per_state = int(np.prod(self.sat + 1)) if n_timers else 1
        sizes = [t.size for t in timers]
        self.region_strides = strides(sizes)
        n_regions = int(np.prod(sizes, dtype=np.int64)) if timers else 1
        names = {name: k for k, name in enumerate(rule.transition_names)}
        self.held: np.ndarray
        self.target: np.ndarray
        self.reset: np.ndarray
        self.transition: np.ndarray
        if like is not None:
            self.held = like.held
            self.target = like.target.copy()
            self.reset = like.reset.copy()
            renumber = np.array([names.get(n, -1) for n in like.rule.transition_names] + [-1])
            self.transition = renumber[like.transition]  # -1 stays -1 (the last entry)
        else:
            self.held = np.zeros((n_states, n_classes, n_timers), dtype=bool)
            self.target = np.zeros((n_states, n_regions, n_classes), dtype=np.int64)
            self.reset = np.zeros((n_states, n_regions, n_classes, n_timers), dtype=bool)
            self.transition = np.full((n_states, n_regions, n_classes), -1, dtype=np.int64)
        zero = [0] * n_timers
        region_counts = [
            [
                timers[k].representative((r // self.region_strides[k]) % sizes[k])
                for k in range(n_timers)
            ]
            for r in range(n_regions)
        ]
        for s in range(n_states) if like is None else sorted(fresh):
            if n_timers and like is None:
                for c, rep in enumerate(self.reps):
                    self.held[s, c, :] = rule.holding(s, rep, zero)
            self._select_rows(s, region_counts, names)

    def _select_rows(
        self, state: int, region_counts: list[list[int]], names: dict[str, int]
    ) -> None:
        """The rule's rows of one state. Classes that differ only in inputs the state's
        transitions do not read select alike (so do timer regions that differ only in timers
        they do not read): the rule runs once per group, its result copied to the members."""
        read = self._read_from(state)
        class_group, class_first = self._class_groups(read)
        region_group, region_first = _groups(
            [tuple(c for c, t in zip(counts, self.timers, strict=True) if t.name in read)
             for counts in region_counts]
        )  # fmt: skip
        shape = (len(region_first), len(class_first))
        target = np.zeros(shape, dtype=np.int64)
        transition = np.full(shape, -1, dtype=np.int64)
        reset = np.zeros((*shape, len(self.timers)), dtype=bool)
        for gr, r in enumerate(region_first):
            for gc, c in enumerate(class_first):
                to, resets, name = self.rule.select(state, self.reps[c], region_counts[r])
                target[gr, gc] = to
                if name is not None:
                    transition[gr, gc] = names[name]
                for k in resets:
                    reset[gr, gc, k] = True
        rows, cols = region_group[:, None], class_group[None, :]
        self.target[state] = target[rows, cols]
        self.transition[state] = transition[rows, cols]
        self.reset[state] = reset[rows, cols]

    def _class_groups(self, read: set[str]) -> tuple[np.ndarray, list[int]]:
        """Classes grouped by their regions of the inputs in ``read``: each class's group and
        each group's first class. A class's key is its mixed-radix index with the other
        inputs' digits left out (two classes have the same key exactly when their
        representatives agree on every input in ``read``)."""
        index = np.arange(self.n_classes, dtype=np.int64)
        key = np.zeros(self.n_classes, dtype=np.int64)
        for part, stride in zip(self.inputs, self.class_strides, strict=True):
            if part.name in read:
                key += index // stride % part.size * stride
        _, first, group = np.unique(key, return_index=True, return_inverse=True)
        return group, first.tolist()

    def _read_from(self, state: int) -> set[str]:
        """The names that the guards of the transitions from ``state`` mention."""
        name = self.rule.state_names[state]
        read: set[str] = set()
        for t in self.rule.spec.transitions:
            if name in t.sources:
                read |= ex.names(t.when)
        return read

    def region(self, counts: np.ndarray) -> np.ndarray:
        """The timer-region index of counts shaped (..., n_timers)."""
        out = np.zeros(counts.shape[:-1], dtype=np.int64)
        for k, t in enumerate(self.timers):
            region_k = np.zeros(counts.shape[:-1], dtype=np.int64)
            for cut in t.cuts:
                region_k += counts[..., k] >= cut
            out += region_k * self.region_strides[k]
        return out

    def advance(
        self, states: np.ndarray, counts: np.ndarray, classes: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """From configurations (states (N,), counts (N, K)), under every valid class (or
        only ``classes``, C of them):

        returns targets (N, C), counts after the tick (N, C, K), transitions taken (N, C; -1
        when the state stayed).
        """
        n_states, n_regions, n_classes = self.target.shape
        if classes is None:
            h = self.held[states]  # (N, C, K)
            cls: Any = np.arange(n_classes)[None, :]
        else:
            h = self.held[states[:, None], classes[None, :]]
            cls = classes[None, :]
        new_counts = np.where(h, np.minimum(counts[:, None, :] + 1, self.sat), 0)
        # one flat index per (configuration, class) into the (state, region, class) rows
        at = (states[:, None] * n_regions + self.region(new_counts)) * n_classes + cls
        targets = self.target.reshape(-1)[at]
        resets = self.reset.reshape(n_states * n_regions * n_classes, len(self.timers))[at]
        transitions = self.transition.reshape(-1)[at]
        return targets, np.where(resets, 0, new_counts), transitions

    def encode_counts(self, counts: np.ndarray) -> np.ndarray:
        out = np.zeros(counts.shape[:-1], dtype=np.int64)
        for k, stride in enumerate(self.count_strides.tolist()):
            out += counts[..., k] * stride
        return out

    def decode_counts(self, codes: np.ndarray) -> np.ndarray:
        if not self.timers:
            return np.zeros((*codes.shape, 0), dtype=np.int64)
        return np.stack(
            [codes // self.count_strides[k] % (self.sat[k] + 1) for k in range(len(self.timers))],
            axis=-1,
        )


def _groups(keys: list[tuple[Any, ...]]) -> tuple[np.ndarray, list[int]]:
    """Each key's group (numbered in order of first appearance) and each group's first
    member."""
    index: dict[tuple[Any, ...], int] = {}
    first: list[int] = []
    group = np.empty(len(keys), dtype=np.int64)
    for k, key in enumerate(keys):
        g = index.setdefault(key, len(first))
        if g == len(first):
            first.append(k)
        group[k] = g
    return group, first
