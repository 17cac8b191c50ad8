"""Plug-ins are guests: every call into a plug-in is made through a guard that names it.

A plug-in is a part registered from outside auvsim (:mod:`auvsim.core.registry`): a controller,
an estimator, a sea floor, a QP backend or a vehicle model whose code is not in the ``auvsim``
package. auvsim's own parts are not guarded: they run as they are (the fused compiled step
included), so a guard costs the built-in closed loop nothing.

* **At load** (:func:`at_load`), before the run: a call that raises, or a contract check that
  fails (a vehicle's ``rates`` keys and types, an estimator's arrays, a floor's type), is a
  :class:`~auvsim.core.errors.ScenarioError` (exit 2) naming the key, the plug-in, its module and
  the call.
* **In the loop**: the guards (:class:`GuardedController`, :class:`GuardedEstimator`,
  :func:`guard_qp`) turn an exception, or a return of the wrong kind, into a :class:`PluginError`
  naming the plug-in, its module and the call; the loop (:func:`auvsim.loop.simulate.simulate`)
  adds the step and the time. A sweep records the case as failed with that line.
* **No part writes into another's arrays**: a guest gets read-only views of what it is given
  (the estimate, the true state, the measurement); a write is a :class:`PluginError` naming it.
"""

from __future__ import annotations

import numbers

import numpy as np

from .errors import ScenarioError


def is_guest(obj) -> bool:
    """Whether ``obj`` (a factory, a class, a function) comes from outside the ``auvsim`` package."""
    module = getattr(obj, "__module__", None) or ""
    return not (module == "auvsim" or module.startswith("auvsim."))


def module_of(obj) -> str:
    return getattr(obj, "__module__", None) or "?"


def label(kind: str, name: str, module: str) -> str:
    """``controller plug-in 'toy' (module my_pkg.toy)``."""
    return f"{kind} plug-in {name!r} (module {module})"


class PluginError(Exception):
    """A plug-in's call raised, or returned what its contract forbids, during a run. ``str``: one
    line naming the plug-in, its module, the call and (once the loop has added it) the step."""

    def __init__(self, who: str, call: str, what: str, where: str = ""):
        self.who, self.call, self.what, self.where = who, call, what, where
        super().__init__(self._text())

    def _text(self) -> str:
        at = f" at {self.where}" if self.where else ""
        return f"{self.who}: {self.call}{at}: {self.what}"

    def at(self, where: str) -> PluginError:
        """This error with the step it happened at (the first one given holds)."""
        if not self.where:
            self.where = where
            self.args = (self._text(),)
        return self


def raised(exc: BaseException) -> str:
    """What a guest's exception says: its type and message; a write into a read-only view named as such."""
    text = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, ValueError) and "read-only" in str(exc):
        return f"wrote into an array it is given read-only, which belongs to another part ({text})"
    return f"raised {text}"


class ContractError(ScenarioError):
    """A plug-in that breaks its contract at load (exit 2): one line ``KEY: PLUG-IN: CALL: WHAT``,
    to which the builder adds the scenario's name (:meth:`named`)."""

    def named(self, source: str) -> ScenarioError:
        return ScenarioError([f"{source}: {p}" for p in self.problems])


def at_load(kind: str, name: str, module: str, call: str, fn, *args, key: str = ""):
    """``fn(*args)``, a plug-in's call at load: an exception is a :class:`ContractError` naming
    ``key``, the plug-in and the call (a ``ScenarioError`` of its own goes through as it is)."""
    try:
        return fn(*args)
    except ScenarioError:
        raise
    except Exception as exc:  # noqa: BLE001 - a guest's failure, named
        raise contract(kind, name, module, call, raised(exc), key=key) from None


def contract(kind: str, name: str, module: str, call: str, what: str, key: str = "") -> ContractError:
    """The exit-2 error of a plug-in that breaks its contract at load."""
    where = f"{key}: " if key else ""
    return ContractError([f"{where}{label(kind, name, module)}: {call}: {what}"])


def is_real(v) -> bool:
    """A real number (not a string, not an array)."""
    t = type(v)
    if t is float or t is int:
        return True
    return isinstance(v, (numbers.Real, np.floating, np.integer)) and not isinstance(v, (str, bytes, np.ndarray))


def is_int(v) -> bool:
    t = type(v)
    if t is int:
        return True
    return isinstance(v, (numbers.Integral, np.integer)) and not isinstance(v, bool)


def _shown(v) -> str:
    text = repr(v)
    return (text[:60] + "...") if len(text) > 60 else text


def read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (the owner keeps writing ``a``; the view sees it)."""
    v = a.view()
    v.flags.writeable = False
    return v


class _Views:
    """Read-only views of the arrays a guest is given, made once per array (an owner that keeps
    its array, as auvsim's parts do, costs one view for the run)."""

    def __init__(self):
        self._src: list = []
        self._views: list = []

    def of(self, a, slot: int):
        if not isinstance(a, np.ndarray):
            return a
        while len(self._src) <= slot:
            self._src.append(None)
            self._views.append(None)
        if self._src[slot] is not a:
            self._src[slot], self._views[slot] = a, read_only(a)
        return self._views[slot]


# what a controller's step returns (auvsim.mpc.base.StepInfo): real numbers the loop records
STEP_INFO_REALS = ("beta", "slack_pitch", "slack_altitude", "weight", "solve_time_s")
STEP_INFO_INTS = ("status", "iterations")


class _Guard:
    """A plug-in behind its guard: attributes read and written reach the plug-in itself; each of
    the ``OPTIONAL`` methods the plug-in has is offered through the guard's ``_<name>`` (the loop
    asks whether it has them, by hasattr); ``_who`` names it in every message."""

    KIND: str = ""
    OPTIONAL: tuple[str, ...] = ()

    def __init__(self, inner, name: str, module: str):
        self.__dict__["_inner"] = inner
        self.__dict__["_who"] = label(self.KIND, name, module)
        self.__dict__["_views"] = _Views()
        for optional in self.OPTIONAL:
            if callable(getattr(inner, optional, None)):
                self.__dict__[optional] = getattr(self, "_" + optional)

    def __getattr__(self, attr):
        return getattr(self._inner, attr)

    def __setattr__(self, attr, value):
        setattr(self._inner, attr, value)


class GuardedController(_Guard):
    """A controller plug-in behind its guard: ``step`` gets a read-only view of the estimate and
    must return a step info (:class:`auvsim.mpc.base.StepInfo`: ``beta`` and the other figures
    real numbers, ``status`` and ``iterations`` integers); anything else is reached through."""

    KIND, OPTIONAL = "controller", ("prediction", "warm_up")

    def step(self, x_hat):
        try:
            info = self._inner.step(self._views.of(x_hat, 0))
        except Exception as exc:  # noqa: BLE001 - a guest's failure, named
            raise PluginError(self._who, "step(x_hat)", raised(exc)) from None
        for f in STEP_INFO_REALS + STEP_INFO_INTS:
            v = getattr(info, f, _MISSING)
            if v is _MISSING:
                raise PluginError(
                    self._who,
                    "step(x_hat)",
                    f"returned {_shown(info)} ({type(info).__name__}), which "
                    f"has no {f}; expected a StepInfo (auvsim.mpc.StepInfo)",
                )
            ok = is_int(v) if f in STEP_INFO_INTS else is_real(v)
            if not ok:
                expected = "an integer" if f in STEP_INFO_INTS else "a real number"
                raise PluginError(
                    self._who, "step(x_hat)", f"returned {f} = {_shown(v)} (a {type(v).__name__}); expected {expected}"
                )
        return info

    def _prediction(self):
        try:
            return self._inner.prediction()
        except Exception as exc:  # noqa: BLE001
            raise PluginError(self._who, "prediction()", raised(exc)) from None

    def _warm_up(self, x):
        try:
            return self._inner.warm_up(read_only(x))
        except Exception as exc:  # noqa: BLE001
            raise PluginError(self._who, "warm_up(x)", raised(exc), "the warm-up before the run") from None


_MISSING = object()


class GuardedEstimator(_Guard):
    """An estimator plug-in behind its guard: the measurement and the true state reach it as
    read-only views; ``step_flags`` must return an integer (the flags), ``nees`` a real number."""

    KIND, OPTIONAL = "estimator", ("start", "nees_block", "repair")

    def _call(self, call: str, fn, *args, **kw):
        try:
            return fn(*args, **kw)
        except Exception as exc:  # noqa: BLE001 - a guest's failure, named
            raise PluginError(self._who, call, raised(exc)) from None

    def _start(self, x_true, y, rng):
        return self._call("start(x_true, y, rng)", self._inner.start, read_only(x_true), self._views.of(y, 0), rng)

    def step_flags(self, beta, y, **kw):
        r = self._call("step_flags(beta, y)", self._inner.step_flags, beta, self._views.of(y, 0), **kw)
        if not is_int(r):
            raise PluginError(
                self._who,
                "step_flags(beta, y)",
                f"returned {_shown(r)} (a {type(r).__name__}); "
                "expected the step's flags, an integer (auvsim.estimation.ESTIMATOR_FLAGS)",
            )
        return r

    def nees(self, x_true):
        return self._real("nees(x_true)", self._inner.nees, x_true)

    def _nees_block(self, x_true):
        return self._real("nees_block(x_true)", self._inner.nees_block, x_true)

    def _real(self, call: str, fn, x_true):
        """``fn(x_true)`` on a read-only view, which must return a real number."""
        r = self._call(call, fn, read_only(x_true))
        if not is_real(r):
            raise PluginError(self._who, call, f"returned {_shown(r)} (a {type(r).__name__}); expected a real number")
        return r

    def _repair(self):
        return self._call("repair()", self._inner.repair)


def check_estimator(est, nx: int, name: str, module: str) -> None:
    """An estimator plug-in's arrays at load: ``x`` a float vector of the model's ``nx`` states,
    ``cov`` its ``nx x nx`` covariance, ``nis`` an array; ``step_flags`` and ``nees`` callable."""

    def bad(what):
        return contract("estimator", name, module, "the built estimator", what, key="estimator.kind")

    for attr in ("step_flags", "nees"):
        if not callable(getattr(est, attr, None)):
            raise bad(f"has no method {attr}()")
    for attr, shape in (("x", (nx,)), ("cov", (nx, nx))):
        a = getattr(est, attr, None)
        if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype.kind != "f":
            got = f"{type(a).__name__}" + (f" of shape {a.shape}, dtype {a.dtype}" if isinstance(a, np.ndarray) else "")
            raise bad(f"{attr} is {got}; expected a float array of shape {shape}")
    nis = getattr(est, "nis", None)
    if not isinstance(nis, np.ndarray) or nis.size < 1:
        raise bad(f"nis is {type(nis).__name__}; expected a float array of one element (the last NIS)")


def check_controller(ctrl, name: str, module: str) -> None:
    """A controller plug-in at load: it has a ``step(x_hat)``."""
    if not callable(getattr(ctrl, "step", None)):
        raise contract(
            "controller",
            name,
            module,
            "the built controller",
            f"{type(ctrl).__name__} has no method step(x_hat)",
            key="controller.model",
        )


def guard_qp(qp, name: str, module: str, statuses) -> None:
    """A QP backend plug-in's ``solve`` behind its guard (on the instance): an exception, a status
    that is not one of :class:`auvsim.mpc.base.Status`, or ``iterations`` / ``solve_time_s`` of
    the wrong kind, is a :class:`PluginError` naming the backend. ``statuses``: the valid ones."""
    statuses = {int(s) for s in statuses}
    who = label("QP backend", name, module)
    solve = qp.solve

    def guarded(update_H=True, update_G=True, update_bounds=True):
        call = "solve(update_H, update_G, update_bounds)"
        try:
            status = solve(update_H, update_G, update_bounds)
        except Exception as exc:  # noqa: BLE001 - a guest's failure, named
            raise PluginError(who, call, raised(exc)) from None
        if not is_int(status) or int(status) not in statuses:
            raise PluginError(
                who,
                call,
                f"returned {_shown(status)} (a {type(status).__name__}); expected a status of auvsim.mpc.Status",
            )
        if not is_int(qp.iterations) or not is_real(qp.solve_time_s):
            raise PluginError(
                who,
                call,
                f"left iterations = {_shown(qp.iterations)}, solve_time_s = "
                f"{_shown(qp.solve_time_s)}; expected an integer and a real number",
            )
        return status

    qp.solve = guarded
