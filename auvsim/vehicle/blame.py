"""The one place that words an exception raised inside a vehicle model's own code (its ``load``, or
its ``rates`` while :mod:`auvsim.vehicle.codegen` traces them on CasADi symbols): the message names
the model and the file and line of the model's code where it happened, and for the usual mistakes
(a Python branch on a state, Python's ``math`` on a symbol, a function the math namespace lacks)
says what to write instead, so that a user's bug is not reported as a problem of the parameter
values. Every caller (the loop's set-up, ``auvsim validate``, ``auvsim vehicles``, the code
generator) goes through :func:`describe` or :func:`model_error`."""

from __future__ import annotations

import contextlib
import inspect
import linecache
import traceback

# what CasADi says when a symbolic expression is used where Python needs True or False
SYMBOLIC_TRUTH = "truth value of a CasADi"
BRANCH_HINT = (
    "a Python if (or and, or, min, max) on a state, the input or a parameter: the equations are "
    "evaluated on CasADi symbols, so write m.if_else(condition, then, otherwise), m.fmin, m.fmax "
    "(docs/vehicles.md, a vehicle of your own)"
)
SYMBOLIC_FLOAT = "float() of a CasADi symbol"
PYTHON_MATH_HINT = (
    "Python's math (or float(), round()) on a state, the input or a parameter: the equations are "
    "evaluated on CasADi symbols, so use the math namespace m (m.sin, m.sqrt, ...)"
)


@contextlib.contextmanager
def symbols_refuse_float():
    """While a model's equations are traced: ``float()`` of a CasADi symbol (what Python's
    ``math.sin``, ``float()`` or ``round()`` do with one) raises TypeError instead of returning
    CasADi's silent NaN, which would be compiled into the model as a constant. Numbers (constant
    expressions) convert as before."""
    import casadi

    original = casadi.SX.__float__

    def refuse(self, *args):
        if not self.is_constant():
            raise TypeError(SYMBOLIC_FLOAT)
        return original(self, *args)

    casadi.SX.__float__ = refuse
    try:
        yield
    finally:
        casadi.SX.__float__ = original


def _package(module_name: str | None) -> str:
    return (module_name or "").partition(".")[0]


def model_frame(exc: BaseException, model) -> tuple[str, int, str] | None:
    """``(file, line, source line)`` of the deepest frame of ``exc``'s traceback that runs the model's
    own code (a module of the package that defines its ``rates`` or ``load``), or None; auvsim's own
    models are not blamed (their code is tested: what fails in it is the values)."""
    owners = {_package(getattr(f, "__module__", None)) for f in (model.rates, model.load) if f is not None}
    owners -= {"", "auvsim"}
    files = set()
    for f in (model.rates, model.load):
        try:
            if f is not None and _package(getattr(f, "__module__", None)) != "auvsim":
                files.add(inspect.getsourcefile(f))
        except TypeError:
            pass
    found = None
    for frame, lineno in traceback.walk_tb(exc.__traceback__):
        package = _package(frame.f_globals.get("__name__"))
        if package != "auvsim" and (frame.f_code.co_filename in files or package in owners):
            found = (frame.f_code.co_filename, lineno)
    if found is None:
        return None
    return found[0], found[1], linecache.getline(found[0], found[1]).strip()


def _text_and_hint(exc: BaseException) -> tuple[str, str]:
    """The exception's message on one line (CasADi's own C++ file and line dropped) and the remedy
    of the usual mistake it shows, or ""."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if SYMBOLIC_TRUTH in text:
        return "Cannot compute the truth value of a CasADi symbolic expression", f"; {BRANCH_HINT}"
    if isinstance(exc, AttributeError) and "'types.SimpleNamespace'" in text:  # m.tan: not in the math namespace
        import casadi

        from .composed import _namespace

        return text, f"; the math namespace m has {', '.join(sorted(vars(_namespace(casadi))))}"
    if isinstance(exc, TypeError) and SYMBOLIC_FLOAT in text:
        return text, f"; {PYTHON_MATH_HINT}"
    return text, ""


def describe(exc: BaseException, model, what: str) -> str | None:
    """``"vehicle model 'NAME': WHAT raised TYPE at FILE:LINE (code): message[; hint]"`` when the
    exception came from the model's own code, else None (then it is about the values)."""
    where = model_frame(exc, model)
    if where is None:
        return None
    file, line, code = where
    text, hint = _text_and_hint(exc)
    shown = f" ({code})" if code else ""
    return f"vehicle model {model.name!r}: {what} raised {type(exc).__name__} at {file}:{line}{shown}: {text}{hint}"


def model_error(model, exc: BaseException) -> str:
    """The one line for an exception raised while the code generator traced the model's equations
    (:func:`auvsim.vehicle.codegen.generate_source`): the line of the model's own code where it
    failed (:func:`describe`); else (auvsim's own models, or auvsim's check of what ``rates``
    returned, which names the model itself) the message, with the innermost frame."""
    said = describe(exc, model, "its rates")
    if said:
        return said
    text, hint = _text_and_hint(exc)
    if text.startswith(f"vehicle model {model.name!r}"):
        return text + hint
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {tb[-1].filename}:{tb[-1].lineno}" if tb else ""
    return f"vehicle model {model.name!r}: its equations cannot be compiled{where}: {type(exc).__name__}: {text}{hint}"
