"""Compiled code calling compiled code by address: how auvsim's kernels reach a vehicle model's
generated kernels (:mod:`auvsim.vehicle.codegen`) without being compiled once per model.

A vehicle model's kernels are numba ``cfunc`` objects, one C function each, of the C signature
``void f(double*, ..., double, ...)``: arrays as pointers to their first element, scalars as
doubles. :func:`call` inside a kernel, ``call(address, (P, x, beta, h, out, ...))``, emits one
indirect call to the C function at ``address`` (an int64 held in an array, so kernels take the
model as data), passing each array's data pointer and each scalar as a double. The kernels that
call it (the plant, the EKF, the LTV linearisation) are therefore compiled, cached and prebuilt
once, whatever the vehicle; the model's own code is compiled once per model.

Called from Python (the pure-Python path, ``AUVSIM_NUMBA=0``, or a kernel's ``py_func``), the
address is looked up in :data:`PYTHON_TARGETS`, where the generator registers each kernel's Python
twin (the same straight-line code on NumPy arrays).

Only C-contiguous float64 arrays may be passed (the generated code indexes them as flat row-major
buffers); anything else is refused when the calling kernel is compiled. The callee must not be
given aliased input and output arrays (the generated code reads inputs while writing outputs).
"""

from __future__ import annotations

from .jit import COMPILED

PYTHON_TARGETS: dict = {}  # address -> the generated kernel's Python twin


def call(address, args):
    """Call the kernel at ``address`` with the tuple ``args`` (arrays and numbers)."""
    PYTHON_TARGETS[int(address)](*args)


if COMPILED:  # pragma: no cover - exercised where numba is installed (always, with the test extras)
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic, overload

    @intrinsic
    def _call_address(typingctx, address, args):
        """The indirect call of :func:`call` (numba's code generation)."""
        if not isinstance(address, types.Integer) or not isinstance(args, types.BaseTuple):
            return None
        for t in args.types:
            if isinstance(t, types.Array):
                if t.dtype != types.float64 or t.layout != "C":
                    raise TypeError(f"auvsim.core.fnptr.call: arrays must be C-contiguous float64, got {t}")
            elif not isinstance(t, (types.Float, types.Integer, types.Boolean)):
                raise TypeError(f"auvsim.core.fnptr.call: arguments must be arrays or numbers, got {t}")

        def codegen(context, builder, signature, llargs):
            addr, tup = llargs
            values, lltypes = [], []
            for i, t in enumerate(signature.args[1].types):
                v = builder.extract_value(tup, i)
                if isinstance(t, types.Array):
                    data = context.make_array(t)(context, builder, v).data
                    values.append(data)
                    lltypes.append(data.type)
                else:
                    values.append(context.cast(builder, v, t, types.float64))
                    lltypes.append(ir.DoubleType())
            fnty = ir.FunctionType(ir.VoidType(), lltypes)
            builder.call(builder.inttoptr(addr, fnty.as_pointer()), values)
            return context.get_dummy_value()

        return types.none(address, args), codegen

    @overload(call, inline="always")
    def _call_overload(address, args):
        def impl(address, args):
            _call_address(address, args)

        return impl
