"""A vehicle model's parameters as data: owns the walk of a parameter object (fields of
dataclasses and pydantic models, mapping values, list and array entries, in declaration order)
into its float leaves, each an entry of the generated kernels' parameter vector ``P``, and its
structure (every leaf's path and kind, with the values of the structural leaves: booleans,
integers, strings but the ``name``), which the generated code may depend on; and the copy of the
object with its float leaves replaced by CasADi symbols (:func:`rebuild`). See
:mod:`auvsim.vehicle.codegen`, "Parameters are data".
"""

from __future__ import annotations

import dataclasses

import numpy as np


def _fields(obj):
    """``(name, value)`` of an object's parameters in declaration order, or None for a leaf."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)]
    fields = getattr(type(obj), "model_fields", None)  # pydantic
    if fields is not None:
        return [(n, getattr(obj, n)) for n in fields]
    if isinstance(obj, dict):
        return list(obj.items())
    if isinstance(obj, (list, tuple)):
        return list(enumerate(obj))
    if isinstance(obj, np.ndarray) and obj.dtype.kind in "fiu" and obj.ndim > 0:
        return None
    if hasattr(obj, "__dict__") and not isinstance(obj, type) and not callable(obj):
        return list(vars(obj).items())
    return None


def _walk(obj, path, floats, structure):
    """Collect the float leaves (path, value) into ``floats`` and the structure (paths of every leaf,
    with the structural values) into ``structure``."""
    if isinstance(obj, np.ndarray) and obj.dtype.kind in "fiu" and obj.ndim > 0:
        for idx in np.ndindex(obj.shape):
            floats.append((f"{path}[{','.join(map(str, idx))}]", float(obj[idx])))
        structure.append((path, "array", obj.shape))
        return
    if isinstance(obj, (bool, np.bool_)):
        structure.append((path, "bool", bool(obj)))
        return
    if isinstance(obj, (float, np.floating)):
        floats.append((path, float(obj)))
        structure.append((path, "float"))
        return
    if isinstance(obj, (int, np.integer)):
        structure.append((path, "int", int(obj)))
        return
    if isinstance(obj, str) or obj is None:
        structure.append((path, "str", None if path.rsplit(".", 1)[-1] == "name" else obj))
        return
    fields = _fields(obj)
    if fields is None:
        structure.append((path, "opaque", repr(type(obj))))
        return
    structure.append((path, type(obj).__qualname__, len(fields)))
    for name, value in fields:
        _walk(value, f"{path}.{name}" if path else str(name), floats, structure)


def parameter_leaves(params):
    """``(floats, structure)``: the model parameters' float leaves ``[(path, value)]`` in order, and
    the structure (every leaf's path and kind, with the value of each structural leaf)."""
    floats, structure = [], []
    _walk(params, "", floats, structure)
    return floats, structure


def rebuild(obj, leaves):
    """A copy of ``obj`` with every float leaf replaced by the next item of the iterator ``leaves``
    (CasADi symbols), constructed without validation (``__init__`` may check values a symbol has not)."""
    if isinstance(obj, np.ndarray) and obj.dtype.kind in "fiu" and obj.ndim > 0:
        out = np.empty(obj.shape, dtype=object)
        for idx in np.ndindex(obj.shape):
            out[idx] = next(leaves)
        return out
    if isinstance(obj, (bool, np.bool_, int, np.integer, str)) or obj is None:
        return obj
    if isinstance(obj, (float, np.floating)):
        return next(leaves)
    if isinstance(obj, dict):
        return {k: rebuild(v, leaves) for k, v in obj.items()}
    if isinstance(obj, list):
        return [rebuild(v, leaves) for v in obj]
    if isinstance(obj, tuple):
        return tuple(rebuild(v, leaves) for v in obj)
    fields = _fields(obj)
    if fields is None:
        return obj
    new = object.__new__(type(obj))
    values = {n: rebuild(v, leaves) for n, v in fields}
    if getattr(type(obj), "model_fields", None) is not None:  # pydantic: its own constructor without checks
        return type(obj).model_construct(**values)
    for n, v in values.items():
        object.__setattr__(new, n, v)
    return new
