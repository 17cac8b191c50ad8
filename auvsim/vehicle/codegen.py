"""Compiled kernels generated from a vehicle model's own equations: one path for every model.

Owns the kernels' CasADi functions (:func:`generate_source`), their cache key, and writing, caching
and loading the generated module (:func:`generated_module`, :func:`parameter_vector`); the walk of
the parameters is :mod:`.paramtree`, the instruction list as Python source :mod:`.pysource`.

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
generator's sources (this module, :mod:`.pysource`, :mod:`.paramtree`, :mod:`.composed`), the
model's source file, the parameters' structure and structural values, the roles held constant, and
the numba, CasADi and Python versions: a model whose source changes is generated again. The file is
written under a temporary name and renamed (two processes may race: both write the same text), then
its sha256 digest beside it, the same way (:mod:`auvsim.core.kernelcache`); the module is executed
from bytes whose digest held, so a damaged, truncated, emptied or foreign file (or one without a
digest) is removed with one line naming it and generated again, never imported. numba's cache of its
``cfunc`` kernels is digested too (:func:`auvsim.core.kernelcache.install_guard`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import sys
import threading
from pathlib import Path

import numpy as np

from . import composed, paramtree, pysource
from .blame import model_error, symbols_refuse_float  # a model's own errors: one wording for every caller
from .paramtree import parameter_leaves, rebuild
from .pysource import _HEADER, _function_source, _gamma_source, emit
from .state import ITH, IU, IW, IXF

GENERATOR_VERSION = "2"
KERNELS = ("euler", "stage", "plant", "cont", "gamma")
K_EULER, K_STAGE, K_PLANT, K_CONT, K_GAMMA = range(5)


ModelCodeError = composed.ModelCodeError  # where it is defined: composed.py (which checks a model's rates)


_KEYS: dict = {}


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
    for module in (None, pysource, paramtree, composed):  # the generator's sources: this module and its parts
        h.update(Path(__file__ if module is None else module.__file__).read_bytes())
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
        proxy = rebuild(params, iter([Ps[i] for i in range(n_model)]))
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
        from ..core.kernelcache import read_verified, write_with_digest

        path = cache_path("models") / f"{_safe(model.name)}_{key}.py"
        data = read_verified(path)  # None: not there, or damaged (then removed, with one line)
        if data is None:
            with symbols_refuse_float():  # Python's math on a symbol: an error naming the line, not a NaN
                text = generate_source(model, params, constant_roles, key, COMPILED)
            data = text.encode("utf-8")
            write_with_digest(path, data)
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
