"""The supervisor's transition rule, one application at a time, without validating a sample.

:class:`TransitionRule` is what the batch tables, the abstraction and the exporters evaluate on
representative inputs: the same generated code as :meth:`Supervisor.step`, split into the
rule's three parts so a caller can hold the timers' counts at chosen values.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from .model import Spec, Value

__all__ = ["TransitionRule"]


class TransitionRule:
    """Steps 2–4 of a tick (see :mod:`automaton.supervisor`) on validated inputs.

    States are indices into :attr:`state_names`; ``counts`` are the timers' tick counts in spec
    order; ``inputs`` maps every input name to a valid value.
    """

    def __init__(
        self,
        spec: Spec,
        holding: Callable[..., tuple[bool, ...]],
        select: Callable[..., tuple[int, tuple[int, ...], str | None]],
        outputs: Callable[..., tuple[Value, ...]],
    ) -> None:
        self.spec = spec
        self.state_names: tuple[str, ...] = spec.state_names
        self.transition_names: tuple[str, ...] = tuple(t.name for t in spec.transitions)
        self.initial_state = spec.state_names.index(spec.initial_state)
        self.invalid_state = spec.state_names.index(spec.on_invalid)
        self._holding = holding
        self._select = select
        self._outputs = outputs

    def holding(self, state: int, inputs: Mapping[str, Any], prev: Sequence[int]) -> list[bool]:
        """Step 2: which timers' ``while`` holds in ``state`` on ``inputs``."""
        return list(self._holding(state, inputs, prev))

    def select(
        self, state: int, inputs: Mapping[str, Any], counts: Sequence[int]
    ) -> tuple[int, tuple[int, ...], str | None]:
        """Step 3 on counts already updated: the target, the timers reset, the transition's
        name (None when the state stays)."""
        return self._select(state, inputs, counts)

    def outputs(
        self,
        state: int,
        inputs: Mapping[str, Any],
        counts: Sequence[int],
        previous: Sequence[Value],
    ) -> tuple[Value, ...]:
        """Step 4: the outputs of ``state``, ``hold`` taking them from ``previous``."""
        return self._outputs(state, inputs, counts, previous)
