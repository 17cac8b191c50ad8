"""Compiled kernels generated from a vehicle model's own equations: one path for every model.

A model's ``rates`` are written once on a math namespace (:mod:`auvsim.vehicle.models`). Here they
are evaluated once on CasADi symbols, with the model's *parameters as symbols too*, composed with
the paper's states (:func:`auvsim.vehicle.composed.compose`), and differentiated by CasADi. Each
kernel a step needs is a CasADi function whose instruction list (straight-line code on a work
vector: ``OP_MUL``, ``OP_SIN``, ...) is written out as straight-line Python source and compiled by
numba as a C function (``cfunc``):

=========  ======================================================================================
kernel     computes (``P``: the parameter vector, :func:`parameter_vector`)
=========  ======================================================================================
``euler``  ``(P, x, beta, h, xp, A, B)``: the Euler model of eqs. (20)-(21) ``xp = x + h f(x, beta, 0)``
           and its Jacobians ``A = I + h df/dx``, ``B = h df/dbeta`` (eq. 27)
``stage``  ``(P, x, beta, k, A)``: ``k = f(x, beta, 0)`` and ``A = df/dx`` (the EKF's RK4 model)
``plant``  ``(P, z, beta, xi, dz)``: the plant state's derivative, ``z = (x, X, Z, theta*)``
           (eq. 2 with the absolute pitch, ``theta*_dot = -x_f``), floor noise ``xi``
``cont``   ``(P, x, beta, xi, f, A, B)``: ``f(x, beta, xi)`` and ``df/dx``, ``df/dbeta`` at ``xi = 0``
``gamma``  ``(A, B, G, N)``: the condensed QP's sensitivities ``Gamma_i = A_i Gamma_{i-1} + B_i e_i^T``
           for ``i = 1 .. N-1`` (``A`` (N, n, n) the Euler Jacobians, ``G`` (N, n, N); ``Gamma_0``
           and the zeros above the recursion are the caller's), unrolled over the structural
           nonzeros of the Euler Jacobian (CasADi's sparsity of ``A``): each entry is the sum of
           its row's products in ascending column order, the order of a dense product
=========  ======================================================================================

Arrays are flat, row-major (``A[i, j]`` is ``A[i * nx + j]``); inputs and outputs must not alias.
The generic kernels of auvsim (plant, EKF, LTV linearisation) call these by address
(:mod:`auvsim.core.fnptr`), so they are compiled once for every model; a model's kernels are compiled
once per model.

Why this way: CasADi already differentiates the model (so no Jacobian is written by hand and the
NMPC's model is the same expressions), its instruction list is the evaluation order CasADi itself
uses (so the DSRV's numbers agree with the CasADi virtual machine's to rounding), and numba is
the stack's compiler (no C compiler needed at run time).

**Parameters are data.** Every float of the model's parameter object (fields of dataclasses and
pydantic models, mapping values, list and array entries, walked in declaration order) is a symbol,
an entry of ``P``, as are the floor filter's ``a_f``, ``b_f`` (eq. 13) and the values of the roles
a model holds constant (the DSRV's surge). Changing a parameter file, ``--set`` or
``vehicle.length_scale`` changes ``P``, not the code. Booleans, integers and strings (but the
``name``) are *structural*: the generated code may depend on them (the REMUS 100's lift shape).

**The cache.** The generated module is a real file under the user's cache
(:func:`auvsim.core.cachedir.cache_path` ``"models"``) and numba caches its compiled code beside it,
so a second run, and every sweep worker after the first, loads it. Its name carries a key over the
generator's source, the model's source file, the parameters' structure and structural values, the
roles held constant, and the numba, CasADi and Python versions: a model whose source changes is
generated again. The file is written under a temporary name and renamed (two processes may race:
both write the same text), then its sha256 digest beside it, the same way
(:mod:`auvsim.core.kernelcache`); the module is executed from bytes whose digest held, so a
damaged, truncated, emptied or foreign file (or one without a digest) is removed with one line
naming it and generated again, never imported. numba's cache of its ``cfunc`` kernels is digested
too (:func:`auvsim.core.kernelcache.install_guard`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import inspect
import math
import os
import sys
import threading
from pathlib import Path

import numpy as np

from . import composed
from .blame import model_error, symbols_refuse_float  # a model's own errors: one wording for every caller
from .state import ITH, IU, IW, IXF

GENERATOR_VERSION = "2"
KERNELS = ("euler", "stage", "plant", "cont", "gamma")
K_EULER, K_STAGE, K_PLANT, K_CONT, K_GAMMA = range(5)


ModelCodeError = composed.ModelCodeError  # where it is defined: composed.py (which checks a model's rates)


# -- parameters: the leaves of the model's parameter object --------------------------------------------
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


def _rebuild(obj, leaves):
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
        return {k: _rebuild(v, leaves) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_rebuild(v, leaves) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_rebuild(v, leaves) for v in obj)
    fields = _fields(obj)
    if fields is None:
        return obj
    new = object.__new__(type(obj))
    values = {n: _rebuild(v, leaves) for n, v in fields}
    if getattr(type(obj), "model_fields", None) is not None:  # pydantic: its own constructor without checks
        return type(obj).model_construct(**values)
    for n, v in values.items():
        object.__setattr__(new, n, v)
    return new


# -- CasADi's instruction list as Python ---------------------------------------------------------------
def _op_table(ca) -> dict:
    """CasADi operation code -> a Python expression template on ``{a}``, ``{b}`` (CasADi's semantics:
    casadi/core/calculus.h)."""
    t = {
        "ASSIGN": "{a}",
        "ADD": "{a} + {b}",
        "SUB": "{a} - {b}",
        "MUL": "{a} * {b}",
        "DIV": "{a} / {b}",
        "NEG": "-{a}",
        "EXP": "math.exp({a})",
        "LOG": "math.log({a})",
        "POW": "{a} ** {b}",
        "CONSTPOW": "{a} ** {b}",
        "SQRT": "math.sqrt({a})",
        "SQ": "{a} * {a}",
        "TWICE": "2.0 * {a}",
        "SIN": "math.sin({a})",
        "COS": "math.cos({a})",
        "TAN": "math.tan({a})",
        "ASIN": "math.asin({a})",
        "ACOS": "math.acos({a})",
        "ATAN": "math.atan({a})",
        "LT": "1.0 if {a} < {b} else 0.0",
        "LE": "1.0 if {a} <= {b} else 0.0",
        "EQ": "1.0 if {a} == {b} else 0.0",
        "NE": "1.0 if {a} != {b} else 0.0",
        "NOT": "1.0 if {a} == 0.0 else 0.0",
        "AND": "1.0 if ({a} != 0.0 and {b} != 0.0) else 0.0",
        "OR": "1.0 if ({a} != 0.0 or {b} != 0.0) else 0.0",
        "FLOOR": "np.floor({a})",
        "CEIL": "np.ceil({a})",
        "FMOD": "math.fmod({a}, {b})",
        "FABS": "abs({a})",
        "SIGN": "-1.0 if {a} < 0.0 else (1.0 if {a} > 0.0 else {a})",
        "COPYSIGN": "math.copysign({a}, {b})",
        "IF_ELSE_ZERO": "{b} if {a} != 0.0 else 0.0",
        "ERF": "math.erf({a})",
        "FMIN": "np.fmin({a}, {b})",
        "FMAX": "np.fmax({a}, {b})",
        "INV": "1.0 / {a}",
        "SINH": "math.sinh({a})",
        "COSH": "math.cosh({a})",
        "TANH": "math.tanh({a})",
        "ASINH": "math.asinh({a})",
        "ACOSH": "math.acosh({a})",
        "ATANH": "math.atanh({a})",
        "ATAN2": "math.atan2({a}, {b})",
        "HYPOT": "math.hypot({a}, {b})",
        "LOG1P": "math.log1p({a})",
        "EXPM1": "math.expm1({a})",
    }
    return {getattr(ca, f"OP_{k}"): v for k, v in t.items() if hasattr(ca, f"OP_{k}")}


def _literal(v: float) -> str:
    if math.isnan(v):
        return "math.nan"
    if math.isinf(v):
        return "math.inf" if v > 0 else "-math.inf"
    return repr(float(v))


def emit(ca, fn, name: str, args: list[tuple[str, int]], model_name: str) -> list[str]:
    """The body of kernel ``name`` from the CasADi function ``fn`` (SX): ``args`` are its C arguments
    in order, ``(name, size)`` with size 0 for a scalar; the function's inputs are the first ones
    (``P`` first), its outputs the rest (dense row-major arrays, structural zeros written too)."""
    ops = _op_table(ca)
    names = {getattr(ca, n): n[3:] for n in dir(ca) if n.startswith("OP_")}
    n_in = fn.n_in()
    in_args, out_args = args[:n_in], args[n_in:]
    lines = []
    for i, (aname, size) in enumerate(out_args):
        sp = fn.sparsity_out(i)
        rows, cols = sp.get_triplet()
        ncol = sp.size2()
        written = {r * ncol + c for r, c in zip(rows, cols)}
        for k in range(size if size else 1):
            if k not in written:
                lines.append(f"{aname}[{k}] = 0.0" if size else f"{aname} = 0.0")
    flat = []  # per output, nz index -> flat row-major index
    for i in range(fn.n_out()):
        sp = fn.sparsity_out(i)
        rows, cols = sp.get_triplet()
        flat.append([r * sp.size2() + c for r, c in zip(rows, cols)])
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        o = fn.instruction_output(k)
        i = fn.instruction_input(k)
        if op == ca.OP_INPUT:
            aname, size = in_args[i[0]]
            lines.append(f"w{o[0]} = {aname}[{i[1]}]" if size else f"w{o[0]} = {aname}")
        elif op == ca.OP_OUTPUT:
            aname, size = out_args[o[0]]
            lines.append(f"{aname}[{flat[o[0]][o[1]]}] = w{i[0]}" if size else f"{aname} = w{i[0]}")
        elif op == ca.OP_CONST:
            lines.append(f"w{o[0]} = {_literal(fn.instruction_constant(k))}")
        elif op in ops:
            a = f"w{i[0]}"
            b = f"w{i[1]}" if len(i) > 1 else ""
            lines.append(f"w{o[0]} = {ops[op].format(a=a, b=b)}")
        else:
            raise ModelCodeError(
                f"vehicle model {model_name!r}: its equations use CasADi's operation "
                f"{names.get(op, op)}, which auvsim's code generator does not emit "
                "(use the math namespace's functions: docs/vehicles.md)"
            )
    return lines


# -- the generated module ----------------------------------------------------------------------------------
_HEADER = '''"""Generated by auvsim.vehicle.codegen from the vehicle model {model!r}: do not edit (a new
version of the model or of auvsim writes a new file). Key {key}."""
import math

import numpy as np

NAMES = {names!r}
UNITS = {units!r}
NX = {nx}
NP = {np_}
PARAMETERS = {params!r}
FLOOR_ANGLE_INDEX = {floor_angle!r}
CONSTANT_ROLES = {constants!r}
COMPILED = {compiled!r}
'''


def _function_source(name: str, args: list[tuple[str, int]], body: list[str], compiled: bool) -> str:
    """One generated kernel: its Python twin ``<name>_py`` on NumPy arrays (the pure-Python path,
    and :func:`auvsim.core.fnptr.call` from Python) and, when compiled, the C function ``name``
    (numba ``cfunc``) with the same body."""
    twin = [f"def {name}_py({', '.join(a for a, _ in args)}):"]
    twin += [f"    {a} = {a}.reshape(-1)" for a, size in args if size and a != "P"]
    out = "\n".join(twin + [f"    {line}" for line in body]) + "\n"
    if compiled:
        sig = ", ".join("_p" if size else "_d" for _, size in args)
        params = ", ".join(f"{a}_" if size else a for a, size in args)
        head = [f"@cfunc(types.void({sig}), cache=True, error_model='numpy')", f"def {name}({params}):"]
        head += [f"    {a} = carray({a}_, ({size},))" for a, size in args if size]
        out += "\n\n" + "\n".join(head + [f"    {line}" for line in body]) + "\n"
    return out


_KEYS: dict = {}


def _gamma_source(nx: int, pattern: list[tuple[int, int]], compiled: bool) -> str:
    """The ``gamma`` kernel (see the module docstring) for the Euler Jacobian's structural nonzeros
    ``pattern`` ``(row, column)``: the Jacobian's entries of stage i as locals, then, for every
    earlier move j, each row of ``Gamma_i[:, j]`` as the sum of its products, columns ascending."""
    cols = {r: sorted(c for rr, c in pattern if rr == r) for r in range(nx)}
    used = sorted({c for _, c in pattern})
    body = ["for i in range(1, n):", "    a = A[i]", "    gp = G[i - 1]", "    gi = G[i]"]
    body += [f"    a{r}_{c} = a[{r}, {c}]" for r, c in sorted(pattern)]
    body += ["    for j in range(i):"]
    body += [f"        g{c} = gp[{c}, j]" for c in used]
    body += [f"        gi[{r}, j] = {' + '.join(f'a{r}_{c} * g{c}' for c in cols[r]) or '0.0'}" for r in range(nx)]
    body += [f"    for r in range({nx}):", "        gi[r, i] = B[i, r]"]
    out = (
        "def gamma_py(A, B, G, N):\n    n = int(N)\n"
        f"    A, B, G = A.reshape(n, {nx}, {nx}), B.reshape(n, {nx}), G.reshape(n, {nx}, n)\n"
    )
    out += "".join(f"    {line}\n" for line in body)
    if compiled:
        out += (
            "\n\n@cfunc(types.void(_p, _p, _p, _d), cache=True, error_model='numpy')\ndef gamma(A_, B_, G_, N):\n"
            f"    n = int(N)\n    A = carray(A_, (n, {nx}, {nx}))\n    B = carray(B_, (n, {nx}))\n"
            f"    G = carray(G_, (n, {nx}, n))\n"
        )
        out += "".join(f"    {line}\n" for line in body)
    return out


def _key(model, structure, constant_roles, compiled: bool) -> str:
    """The cache key of a model's generated module (see the module docstring); computed once per
    process for a model and parameter structure."""
    memo = (model.name, id(model.rates), model.floor_angle, tuple(structure), tuple(constant_roles), compiled)
    if memo not in _KEYS:
        _KEYS[memo] = _compute_key(model, structure, constant_roles, compiled)
    return _KEYS[memo]


def _compute_key(model, structure, constant_roles, compiled: bool) -> str:
    h = hashlib.sha256()
    h.update(GENERATOR_VERSION.encode())
    h.update(Path(__file__).read_bytes())
    from . import composed

    h.update(Path(composed.__file__).read_bytes())
    try:
        src = inspect.getsourcefile(model.rates)
        h.update(Path(src).read_bytes() if src else model.rates.__qualname__.encode())
    except (TypeError, OSError):
        h.update(repr(model.rates).encode())
    h.update(
        repr(
            (model.name, [s.name for s in model.states], model.floor_angle, structure, tuple(constant_roles), compiled)
        ).encode()
    )
    try:
        import numba

        h.update(numba.__version__.encode())
    except ImportError:
        pass
    h.update(_casadi_version().encode())
    h.update(sys.version.split()[0].encode())
    return h.hexdigest()[:20]


def _casadi_version() -> str:
    import casadi

    return casadi.__version__


def generate_source(model, params, constant_roles, key: str, compiled: bool) -> str:
    """The text of a model's generated module (CasADi is imported here, and only here)."""
    import casadi as ca

    from .composed import Layout, compose, reads_absolute_pitch

    floats, _ = parameter_leaves(params)
    n_model = len(floats)
    roles = tuple(constant_roles)
    np_ = n_model + 2 + len(roles)
    name = model.name
    Ps = ca.SX.sym("P", np_)
    a_f, b_f = Ps[n_model], Ps[n_model + 1]
    constants = {r: Ps[n_model + 2 + j] for j, r in enumerate(roles)}
    beta, xi, h = ca.SX.sym("beta"), ca.SX.sym("xi"), ca.SX.sym("h")
    try:
        floor_angle = model.floor_angle if model.floor_angle is not None else reads_absolute_pitch(model, params)
        layout = Layout(model, bool(floor_angle))
        nx = layout.nx
        proxy = _rebuild(params, iter([Ps[i] for i in range(n_model)]))
        x = ca.SX.sym("x", nx)
        f0 = compose(ca, model, proxy, layout, constants, a_f, b_f, x, beta, 0.0, 0.0)
        fxi = compose(ca, model, proxy, layout, constants, a_f, b_f, x, beta, xi, 0.0)
        z = ca.SX.sym("z", nx + 3)  # (x, X, Z, theta*): auvsim.world.plant
        xz = z[:nx]
        thc = xz[ITH] + z[nx + 2]  # the absolute pitch
        uu = constants.get("u", xz[IU])
        ww = constants.get("w", xz[IW])
        fz = compose(ca, model, proxy, layout, constants, a_f, b_f, xz, beta, xi, z[nx + 2])
        dz = ca.vertcat(fz, uu * ca.cos(thc) + ww * ca.sin(thc), uu * ca.sin(thc) - ww * ca.cos(thc), -xz[IXF])
    except ModelCodeError:
        raise
    except Exception as exc:  # noqa: BLE001 - a model's own code: say whose and where
        raise ModelCodeError(model_error(model, exc)) from None
    xe = x + h * f0
    functions = {
        "euler": (
            ca.Function("euler", [Ps, x, beta, h], [xe, ca.jacobian(xe, x), ca.jacobian(xe, beta)]),
            [("P", np_), ("x", nx), ("beta", 0), ("h", 0), ("xp", nx), ("A", nx * nx), ("B", nx)],
        ),
        "stage": (
            ca.Function("stage", [Ps, x, beta], [f0, ca.jacobian(f0, x)]),
            [("P", np_), ("x", nx), ("beta", 0), ("k", nx), ("A", nx * nx)],
        ),
        "plant": (
            ca.Function("plant", [Ps, z, beta, xi], [dz]),
            [("P", np_), ("z", nx + 3), ("beta", 0), ("xi", 0), ("dz", nx + 3)],
        ),
        "cont": (
            ca.Function("cont", [Ps, x, beta, xi], [fxi, ca.jacobian(f0, x), ca.jacobian(f0, beta)]),
            [("P", np_), ("x", nx), ("beta", 0), ("xi", 0), ("f", nx), ("A", nx * nx), ("B", nx)],
        ),
    }
    text = [
        _HEADER.format(
            model=name,
            key=key,
            names=tuple(layout.names),
            units=tuple(layout.units),
            nx=nx,
            np_=np_,
            params=tuple(p for p, _ in floats) + ("a_f", "b_f") + tuple(f"constant {r}" for r in roles),
            floor_angle=layout.index.get("theta_floor"),
            constants=roles,
            compiled=compiled,
        )
    ]
    if compiled:
        text.append(
            "from numba import carray, cfunc, types\n\n_p = types.CPointer(types.float64)\n_d = types.float64\n"
        )
    for kname in KERNELS[:-1]:
        fn, args = functions[kname]
        text.append("\n" + _function_source(kname, args, emit(ca, fn, kname, args, name), compiled))
    rows, cols = functions["euler"][0].sparsity_out(1).get_triplet()
    text.append("\n" + _gamma_source(nx, list(zip(rows, cols)), compiled))
    return "\n".join(text)


_LOADED: dict = {}
_LOCK = threading.Lock()


def _write_atomic(path: Path, text: str) -> bytes:
    """``text`` into ``path`` (a temporary name, then ``os.replace``), then its digest (the same
    way); the bytes written."""
    from ..core.kernelcache import write_digest

    data = text.encode("utf-8")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    write_digest(path, hashlib.sha256(data).hexdigest())
    return data


def generated_module(model, params, constant_roles=()):
    """The generated kernels of ``model`` for parameters structured like ``params`` with the roles
    ``constant_roles`` held constant: the loaded module (its kernels, ``NAMES``, ``NX``, ``NP``, ...),
    generated and compiled on first use, from the cache after (raises :class:`ModelCodeError`)."""
    from ..core.jit import COMPILED

    _, structure = parameter_leaves(params)
    key = _key(model, structure, constant_roles, COMPILED)
    with _LOCK:
        mod = _LOADED.get(key)
        if mod is not None:
            return mod
        from ..core.cachedir import cache_path
        from ..core.kernelcache import read_verified

        path = cache_path("models") / f"{_safe(model.name)}_{key}.py"
        data = read_verified(path)  # None: not there, or damaged (then removed, with one line)
        if data is None:
            with symbols_refuse_float():  # Python's math on a symbol: an error naming the line, not a NaN
                text = generate_source(model, params, constant_roles, key, COMPILED)
            data = _write_atomic(path, text)
        name = f"auvsim_generated_{path.stem}"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # numba's cache finds a module's globals by its name
        try:  # the verified bytes, not the file again (another process may replace it meanwhile)
            exec(compile(data, str(path), "exec", dont_inherit=True), vars(mod))
        except Exception as exc:  # noqa: BLE001 - numba refused the generated code
            sys.modules.pop(name, None)
            raise ModelCodeError(
                f"vehicle model {model.name!r}: its generated kernels ({path}) do not compile: "
                f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
            ) from None
        mod.ADDRESSES = np.array([_address(mod, k) for k in KERNELS], dtype=np.int64)
        _LOADED[key] = mod
        return mod


def _address(mod, kernel: str) -> int:
    """The C address of a generated kernel (or, pure Python, a key of its own), with its Python twin
    registered under it in :data:`auvsim.core.fnptr.PYTHON_TARGETS`."""
    from ..core.fnptr import PYTHON_TARGETS

    compiled = getattr(mod, kernel, None)
    addr = int(compiled.address) if compiled is not None else -(len(PYTHON_TARGETS) + 1)
    PYTHON_TARGETS[addr] = getattr(mod, f"{kernel}_py")
    return addr


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)[:40] or "model"


def parameter_vector(mod, params, a_f: float, b_f: float, constants: dict) -> np.ndarray:
    """``P`` of a generated module for ``params`` (same structure as when generated), the floor
    filter's ``a_f``, ``b_f`` and the constant roles' values."""
    floats, _ = parameter_leaves(params)
    P = np.empty(mod.NP)
    n = len(floats)
    P[:n] = [v for _, v in floats]
    P[n], P[n + 1] = a_f, b_f
    for j, r in enumerate(mod.CONSTANT_ROLES):
        P[n + 2 + j] = constants[r]
    return P
