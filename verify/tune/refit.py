"""An error model with finer alpha classes, for the trade-off over thresholds.

The risks of :mod:`verify.tune.tradeoff` are exact at the thresholds where the error model has
a cut pair; a model fitted for one spec has pairs only at that spec's thresholds. This refits
the same network on the same held-out data (the model's own provenance) with extra cut pairs
at the given thresholds, keeping its task model and prior::

    python -m verify.tune.refit models/tifc_error_model.json --network models/tifc.pt \\
        --data models/tifc_eval/heldout_risk.jsonl --at 0.25,0.5,0.7,0.9 --out F

Running the network needs the ``taskvet[perception]`` extra.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

from verify.risk.errormodel import ErrorModel, fit_error_model, load_error_model
from verify.risk.fit import network_streams

__all__ = ["refine", "with_pairs"]


def with_pairs(cuts: Sequence[float], thresholds: Sequence[float]) -> tuple[float, ...]:
    """``cuts`` with a cut at each threshold and at the double after it."""
    extra = {x for t in thresholds for x in (t, math.nextafter(t, math.inf))}
    return tuple(sorted(set(cuts) | extra))


def refine(model: ErrorModel, thresholds: Sequence[float], *, network: str, data: str
           ) -> ErrorModel:
    """``model`` refitted on ``data`` read by ``network`` with cut pairs at ``thresholds``."""
    streams, provenance = network_streams(network, seed=0, users=0, trials=0, data=data)
    source = {**model.source, "data": provenance,
              "alpha_pairs_added": [float(t) for t in thresholds]}
    return fit_error_model(
        streams,
        actions=model.actions,
        alpha_cuts=with_pairs(model.alpha_cuts, thresholds),
        task=model.task,
        prior=model.prior,
        source=source,
        ending=model.task.ending,
    )


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model")
    parser.add_argument("--network", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--at", required=True, help="comma-separated thresholds")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    thresholds = [float(x) for x in args.at.split(",") if x.strip()]
    refine(load_error_model(args.model), thresholds, network=args.network,
           data=args.data).save(args.out)


if __name__ == "__main__":
    main()
