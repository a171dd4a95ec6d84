"""What ships: a composed spec without its environment models, the inputs they drove read
from the world again."""

from __future__ import annotations

import dataclasses
from types import MappingProxyType

from . import expr as ex
from ._compose import CompositionError, compose
from .errors import UnsupportedSpecError
from .model import Component, Input, Spec

__all__ = ["shipped"]


def shipped(spec: Spec) -> Spec:
    """The supervisor of ``spec`` as it ships: its components without the environment
    models (``environment: true``), recomposed; an input such a model drove
    (``from: plant.at_goal``) is read from the samples again, with that output's type.

    The result carries no properties, assumptions or risks (they speak of the models);
    a spec without environment models is returned as it is. Raises
    :class:`UnsupportedSpecError` when a component that ships reads a model's state,
    outputs or variables other than through an input, or when every component is a model.
    """
    models = {c.name: c for c in spec.components if c.environment}
    if not models:
        return spec
    kept = tuple(c for c in spec.components if not c.environment)
    if not kept:
        raise UnsupportedSpecError(
            f"spec {spec.name}: every component is an environment model; nothing ships"
        )
    for c in kept:
        _reads_no_model(c, models)
    # A model's choice (``plant.choice``) is an input of the checker's, not of the world's.
    choices = {m.qualify("choice") for m in models.values() if m.choice}
    inputs = {k: v for k, v in spec.inputs.items() if k not in choices}
    for name, (source, output) in spec.feeds.items():
        if source in models:
            domain = models[source].outputs[output].domain if output in models[source].outputs \
                else models[source].variables[output].domain
            inputs[name] = Input(name, domain, None, f"modelled by {source}.{output} when verified")
    feeds = {k: v for k, v in spec.feeds.items() if v[0] not in models}
    try:
        got = compose(kept, inputs, spec.parameters, feeds)
    except CompositionError as exc:  # pragma: no cover - the whole spec composed
        raise UnsupportedSpecError(f"spec {spec.name}: {exc}") from None
    return dataclasses.replace(
        spec,
        inputs=MappingProxyType(dict(got.inputs)),
        timers=MappingProxyType(dict(got.timers)),
        outputs=MappingProxyType(dict(got.outputs)),
        states=MappingProxyType(dict(got.states)),
        on_invalid=got.on_invalid,
        transitions=got.transitions,
        properties=(),
        assumptions=(),
        risks=(),
        components=kept,
        places=MappingProxyType(dict(got.places)),
        feeds=MappingProxyType(feeds),
    )


def _reads_no_model(c: Component, models: dict[str, Component]) -> None:
    for u in c.updates:
        for e in (u.transition.when, *(value for _, value, _ in u.sets)):
            for name in sorted(ex.names(e)):
                head = name.partition(".")[0]
                if "." in name and head in models:
                    raise UnsupportedSpecError(
                        f"component {c.name} reads {name} in transition {u.transition.name}: "
                        f"{head} is an environment model and does not ship; drive an input "
                        f"from it instead (inputs: {{NAME: {{from: {name}}}}})"
                    )

