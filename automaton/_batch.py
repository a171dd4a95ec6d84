"""``Supervisor.run_batch``: many traces at once, from tables derived from ``step``'s semantics.

The configurations of the supervisor that matter for its next state are its state and its
timers' counts, saturated at the last count any comparison distinguishes (see
:mod:`automaton._regions`). Inputs fall into finitely many classes (the product of every
input's regions, plus one class for an invalid sample). The next configuration for every
(configuration, class) pair is computed once, by running the supervisor's own transition rule
on a representative of the class; then a batch is one table lookup per tick, vectorised over
traces. Memory beyond the inputs and the result is O(n_traces): classes are computed for a
chunk of ticks at a time.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _kernel as kernel
from ._regions import InputPartition, partition, region_of
from ._rule import TransitionRule
from ._tables import RuleTables, strides
from .errors import TaskvetError, UnsupportedSpecError
from .model import BoolDomain, EnumDomain, RealDomain

if TYPE_CHECKING:
    import numpy.typing as npt

_TICKS = 64  # ticks per chunk: memory beyond inputs and result is O(n_traces)
_LANES = 1024  # traces stepped together: a (lanes, ticks) tile stays in cache
# Compiled loops: tiles of whole rows where they fit (one contiguous block of each input, which
# the prefetcher streams), their classes (512 KB) in L2; at least 16 traces in flight.
_COMPILED_TILE = 1 << 17
_COMPILED_LANES = 16
_MAX_TABLE = 1 << 26  # entries of the (configuration, class) table
_MAX_FLOAT = 1.7976931348623157e308


class BatchInputError(TaskvetError, ValueError):
    """Arrays given to ``run_batch`` do not fit the spec."""


class BatchRunner:
    def __init__(self, rule: TransitionRule) -> None:
        spec = rule.spec
        exprs = [t.when for t in spec.transitions] + [t.while_ for t in spec.timers.values()]
        self.inputs, self.timers = partition(spec, exprs)
        self.spec = spec
        sizes = [p.size for p in self.inputs]
        n_classes = int(np.prod(sizes, dtype=np.int64)) if sizes else 1
        self.n_classes = n_classes  # the invalid class is n_classes
        self.strides = strides(sizes)
        timer_sizes = [t.saturation + 1 for t in self.timers]
        per_state = int(np.prod(timer_sizes, dtype=np.int64)) if timer_sizes else 1
        n_states = len(rule.state_names)
        n_cfg = n_states * per_state
        width = n_classes + 1
        if n_cfg * width > _MAX_TABLE:
            raise UnsupportedSpecError(
                f"run_batch would need a table of {n_cfg} configurations x {width} input "
                f"classes; the limit is {_MAX_TABLE} entries (fewer enum values or thresholds "
                "help)"
            )
        self.width = width
        self.per_state = per_state
        valid_table = _next_table(RuleTables(rule, self.inputs, self.timers), n_states)
        self.state_of = (np.arange(n_cfg) // per_state).astype(np.int16)
        self.initial = rule.initial_state * per_state
        # Extended classes fold validity into the class index: a real gets a class below its
        # minimum (and NaN) and one above its maximum, an enum one for a bad index, and the
        # `valid` mask one more class at the end.
        self.bounds: list[tuple[float | None, float | None]] = []
        ext_sizes = []
        ext_map: list[Any] = []  # per input: extended index -> valid region, or -1
        self.default_ext: dict[str, int] = {}
        for part in self.inputs:
            d = spec.inputs[part.name].domain
            if isinstance(d, RealDomain):
                self.bounds.append((max(d.min, -_MAX_FLOAT), min(d.max, _MAX_FLOAT)))
                ext_sizes.append(part.size + 2)
                ext_map.append(np.array([-1, *range(part.size), -1]))
                shift = 1
            else:
                self.bounds.append((None, None))
                invalid = [-1] if isinstance(d, EnumDomain) else []
                ext_sizes.append(part.size + len(invalid))
                ext_map.append(np.array([*range(part.size), *invalid]))
                shift = 0
            default = spec.inputs[part.name].default
            if default is not None:
                self.default_ext[part.name] = _default_region(part, default) + shift
        self.ext_strides = strides(ext_sizes)
        n_ext = int(np.prod(ext_sizes, dtype=np.int64)) if ext_sizes else 1
        self.width_ext = n_ext + 1
        if n_cfg * self.width_ext >= 1 << 31:
            raise UnsupportedSpecError("run_batch: the spec's table is too large for int32 keys")
        ext = np.arange(n_ext)
        valid_class = np.zeros(n_ext, dtype=np.int64)
        ok = np.ones(n_ext, dtype=bool)
        for emap, stride, size, vstride in zip(
            ext_map, self.ext_strides, ext_sizes, self.strides, strict=True
        ):
            region = emap[(ext // stride) % size]
            ok &= region >= 0
            valid_class += np.maximum(region, 0) * vstride
        column = np.append(np.where(ok, valid_class, n_classes), n_classes)
        table2d = valid_table.reshape(n_cfg, n_classes + 1)
        next_ext = table2d[:, column].reshape(-1)
        self.next_scaled = (next_ext * self.width_ext).astype(np.int32)
        self.state_after = self.state_of[next_ext]
        self.packed = kernel.pack_states(self.next_scaled, self.state_after)
        self.real_cuts = {p.name: np.asarray(p.cuts, dtype=float) for p in self.inputs}
        # for the compiled encoding; a real without cuts gets NaN, which no value is at or above
        self.real_cut_tuples = {
            p.name: tuple(float(c) for c in p.cuts) or (float("nan"),) for p in self.inputs
        }

    def run(
        self,
        arrays: Mapping[str, npt.ArrayLike],
        valid: npt.ArrayLike | None,
        *,
        compiled: bool | None = None,
    ) -> np.ndarray:
        columns, (n, length) = self._columns(arrays, valid)
        if kernel.COMPILED if compiled is None else compiled:
            return self._run_compiled(columns, n, length)
        out = np.empty((n, length), dtype=np.int16)
        # Per tick: key = configuration * width + class; the table gives the next
        # configuration premultiplied by width, and the state it is in.
        table, state_after = self.next_scaled, self.state_after
        for r0 in range(0, n, _LANES):
            r1 = min(r0 + _LANES, n)
            cfg = np.full(r1 - r0, self.initial * self.width_ext, dtype=np.int32)
            for t0 in range(0, length, _TICKS):
                t1 = min(t0 + _TICKS, length)
                keys = self._classes(
                    columns=columns, i0=r0, i1=r1, t0=t0, t1=t1
                )  # (lanes, ticks), in cache
                kernel.tile_numpy(keys, table, cfg)
                out[r0:r1, t0:t1] = state_after[keys]
        return out

    def _run_compiled(self, columns: Mapping[str, Any], n: int, length: int) -> np.ndarray:
        """The same walk in compiled loops: per tile, each input's encoding adds into the
        classes, then one pass per tick through the table."""
        out = np.empty((n, length), dtype=np.int16)
        ticks = min(length, _COMPILED_TILE // _COMPILED_LANES)
        lanes = max(_COMPILED_LANES, _COMPILED_TILE // max(ticks, 1))
        for r0 in range(0, n, lanes):
            r1 = min(r0 + lanes, n)
            node = np.full(r1 - r0, self.initial * self.width_ext, dtype=np.int64)
            for t0 in range(0, length, ticks):
                t1 = min(t0 + ticks, length)
                cls = np.zeros((r1 - r0, t1 - t0), dtype=np.int32)
                self._encode_compiled(columns, (slice(r0, r1), slice(t0, t1)), cls)
                self._walk_compiled(cls, node, out[r0:r1, t0:t1])
        return out

    def _walk_compiled(self, cls: np.ndarray, node: np.ndarray, out: np.ndarray) -> None:
        if self.packed is None:
            kernel.tile_jit(
                cls=cls, table=self.next_scaled, after=self.state_after, node=node, out=out
            )
        else:
            kernel.tile_packed_jit(cls=cls, packed=self.packed, node=node, out=out)

    def _encode_compiled(
        self, columns: Mapping[str, Any], tile: tuple[slice, slice], cls: np.ndarray
    ) -> None:
        for part, stride, (lo, hi) in zip(self.inputs, self.ext_strides, self.bounds, strict=True):
            arr = columns.get(part.name)
            if arr is None:
                cls += stride * self.default_ext[part.name]
            elif part.cuts or lo is not None:
                cuts = self.real_cut_tuples[part.name]
                kernel.add_real_jit(x=arr[tile], lo=lo, hi=hi, cuts=cuts, stride=stride, cls=cls)
            else:
                kernel.add_index_jit(arr[tile], part.size, stride, cls)
        if "valid" in columns:
            kernel.fill_invalid_jit(columns["valid"][tile], self.width_ext - 1, cls)

    def _columns(
        self, arrays: Mapping[str, npt.ArrayLike], valid: npt.ArrayLike | None
    ) -> tuple[dict[str, Any], tuple[int, int]]:
        known = {p.name for p in self.inputs}
        unknown = sorted(set(arrays) - known)
        if unknown:
            raise BatchInputError(
                f"run_batch got arrays for unknown inputs {unknown}; the inputs are {sorted(known)}"
            )
        shape: tuple[int, int] | None = None
        columns: dict[str, Any] = {}
        for name, raw in list(arrays.items()) + ([("valid", valid)] if valid is not None else []):
            arr = np.asarray(raw)
            if arr.ndim != 2:
                raise BatchInputError(
                    f"run_batch: {name} must be shaped (n_traces, T), got shape {arr.shape}"
                )
            if shape is None:
                shape = (int(arr.shape[0]), int(arr.shape[1]))
            elif arr.shape != shape:
                raise BatchInputError(
                    f"run_batch: {name} has shape {arr.shape}, the others {shape}"
                )
            columns[name] = arr
        if shape is None:
            raise BatchInputError("run_batch needs at least one input array (n_traces, T)")
        for name, inp in self.spec.inputs.items():
            if name not in columns:
                if inp.default is None:
                    raise BatchInputError(
                        f"run_batch needs an array for input {name!r} (it has no default)"
                    )
                continue
            dtype = columns[name].dtype
            d = inp.domain
            if isinstance(d, EnumDomain) and dtype.kind not in "iu":
                raise BatchInputError(
                    f"run_batch: enum input {name!r} must be an integer array of value "
                    f"indices, got dtype {dtype}"
                )
            if isinstance(d, BoolDomain) and dtype.kind != "b":
                raise BatchInputError(
                    f"run_batch: bool input {name!r} must be a bool array, got dtype {dtype}"
                )
            if isinstance(d, RealDomain) and dtype.kind not in "fiu":
                raise BatchInputError(
                    f"run_batch: real input {name!r} must be a float array, got dtype {dtype}"
                )
        if "valid" in columns and columns["valid"].dtype.kind != "b":
            raise BatchInputError("run_batch: valid must be a bool array")
        return columns, shape

    def _classes(self, columns: Mapping[str, Any], i0: int, i1: int, t0: int, t1: int) -> Any:
        """Extended class of each sample of a tile: invalid values get classes of their own."""
        cls = np.zeros((i1 - i0, t1 - t0), dtype=np.int32)
        for part, stride, (lo, hi) in zip(self.inputs, self.ext_strides, self.bounds, strict=True):
            arr = columns.get(part.name)
            if arr is None:
                cls += stride * self.default_ext[part.name]
                continue
            x = arr[i0:i1, t0:t1]
            if part.cuts or lo is not None:  # a real: count the cuts below, bounds included
                # float64 scalars: a Python float would be rounded to a float32 array's type
                region = (x >= np.float64(lo)).astype(np.int32)
                for c in self.real_cuts[part.name]:
                    region += x >= c
                region += x > np.float64(hi)
            elif x.dtype.kind == "b":
                region = x.astype(np.int32)
            else:  # an enum index: anything outside [0, K) becomes K
                region = np.minimum(x.view(f"u{x.dtype.itemsize}"), part.size).astype(np.int32)
            if stride != 1:
                region *= stride
            cls += region
        if "valid" in columns:
            np.copyto(cls, self.width_ext - 1, where=~columns["valid"][i0:i1, t0:t1])
        return cls


def _default_region(part: InputPartition, default: Any) -> int:
    return region_of(part, default)


def _next_table(rules: RuleTables, n_states: int) -> np.ndarray:
    """next[cfg * (n_classes + 1) + cls] for every configuration and class."""
    per_state = rules.per_state
    cfg = np.arange(n_states * per_state)
    targets, counts, _ = rules.advance(cfg // per_state, rules.decode_counts(cfg % per_state))
    table = np.empty((cfg.size, rules.n_classes + 1), dtype=np.int64)
    table[:, : rules.n_classes] = targets * per_state + rules.encode_counts(counts)
    table[:, rules.n_classes] = rules.rule.invalid_state * per_state
    return table.reshape(-1)
