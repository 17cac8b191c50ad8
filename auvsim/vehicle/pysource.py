"""CasADi's instruction list as Python source: owns the translation of a CasADi function's
straight-line instructions (``OP_MUL``, ``OP_SIN``, ...) into the body of a kernel
(:func:`emit`), the generated module's header, and each kernel's source: its Python twin on NumPy
arrays and, compiled, the numba ``cfunc`` of the same body, and the unrolled ``gamma`` kernel.
:mod:`auvsim.vehicle.codegen` builds the CasADi functions and writes, caches and loads the module;
the kernels are listed in its docstring.
"""

from __future__ import annotations

import math

from .composed import ModelCodeError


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
