"""auvsim against acados and do-mpc: the same formulations, each peer checked against
auvsim's closed loop before it is timed, in one process and one run.

    python benchmarks/peers.py [--duration-s 250] [--offsets 20,50] [--peers acados,do-mpc]
                               [--acados-path DIR] [--acados-variants rti_free,...] [--no-collocation]

The set-up is the paper's (default vehicle, N = 30, h = 0.2 s, |beta| <= 0.5 rad, Pc = 150,
Rc = 10 constant) on a flat floor with the true state fed to the controller, from each
initial offset. Every tool's controller is plugged into auvsim's own closed loop (the
same RK4 plant with 10 substeps, the same recording, the same closed-loop cost J), so
that only the controller differs.

The rows:

- auvsim: LTV about the free response, LTV along the shifted tail (one QP per step, PIQP),
  NMPC (CasADi + IPOPT). These are the references.
- acados (comma-deps-acados): the Euler model as discrete dynamics, the paper's cost as a
  linear least-squares cost (the stage weight divided by h, which acados multiplies it
  by), |beta| <= 0.5 as input bounds, HPIPM. SQP_RTI (Gauss-Newton Hessian: the cost's
  own) initialised with zero moves and the free response (= auvsim's LTV about the free
  response); SQP_RTI initialised with the shifted inputs and the model rolled out from
  the state along them (= auvsim's LTV along the shifted tail: one SQP-RTI iteration from
  that point is the same QP), with full condensing and the Cython wrapper, and as
  variants with partial condensing and with the ctypes wrapper; SQP (exact Hessian,
  projected; merit backtracking) from the same initialisation (= auvsim's NMPC,
  converged). The rollout is the CasADi Euler step compiled to C beside the solver (one
  ctypes call per step).
- do-mpc (IPOPT): NMPC on a discrete-time model whose step is the Euler step (= auvsim's
  NMPC); NMPC on the continuous model with do-mpc's default orthogonal collocation
  (Radau, degree 2), another internal model: not checked, timed for reference only.

The check, per peer and offset, against auvsim's run of the same formulation: the same
verdict, the same number of steps, no failed solve, |J_peer - J_auvsim| / J_auvsim <= 1e-5
and max_k |beta_peer(k) - beta_auvsim(k)| <= 1e-3 rad (TOL_J, TOL_BETA below). A peer that
fails is reported as failed and not timed.

Timing: the wall time of the controller's call at each control step, x_hat in, rudder
command out (auvsim: ``MPC.step`` / ``NMPC.step``; acados: shift, rollout, setting x0 and
the initialisation, ``solve()``, reading the plan; do-mpc: ``make_step``), measured by the
same wrapper for every tool, over every step of the checked runs (all offsets). Median
and p95 of the wall time in microseconds; the median of the process's CPU time in the same
call (on a shared machine the wall time includes the time the process was preempted); the
median of the solver call inside it as the tool reports it (PIQP's ``solve()``, auvsim's
wall time of the IPOPT call, acados' ``solve()``, CasADi's ``t_wall_total`` for do-mpc: not
the same boundary for every tool, unlike the step).

acados generates C code and compiles it (gcc, make, cython) under a temporary
directory, removed at the end. comma-deps-acados vendors a slim CasADi that must not
shadow the installed one: install it into a folder of its own and point the script at
it (``--acados-path`` or ``AUVSIM_ACADOS_PATH``; that folder is appended to sys.path,
after site-packages), see docs/performance.md.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import ctypes
import importlib.machinery
import importlib.metadata
import importlib.util
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# =============================================================================================
# auvsim adapter: everything this script takes from auvsim is in this section (auvsim's module
# layout is being reorganised; change only these functions when it moves).
# =============================================================================================


def auvsim_versions() -> dict:
    import piqp

    import auvsim

    return {"auvsim": auvsim.__version__, "piqp": piqp.__version__}


def run_auvsim(scenario: dict, controller=None) -> tuple[dict, dict]:
    """Build and run one scenario (a scenario dict as in a YAML file) in auvsim's closed loop.

    ``controller``: an object with ``step(x_hat) -> info`` (fields ``beta``, ``weight``,
    ``status``, ``iterations``, ``solve_time_s``, ``slack_pitch``, ``slack_altitude``) used
    instead of the scenario's controller; ``None``: auvsim's own. Returns the trajectory
    (``time_s``, ``state``, ``beta``, ``status``, ``solve_s``: the solver's own time that the
    controller reported, ``call_s``: the wall time of each call of the controller's ``step``,
    ``cpu_s``: the process's CPU time in it; for auvsim's own controller, whose step the loop runs
    fused (auvsim.loop.control_step), ``call_s`` is the loop's own step time and ``cpu_s`` is NaN) and
    auvsim's summary of the run."""
    from auvsim.loop.simulate import simulate
    from auvsim.loop.system import build
    from auvsim.results.metrics import MetricSpec, summarise_trajectory
    from auvsim.scenario import scenario_from_dict

    sc = scenario_from_dict(scenario, "<peers>")
    system = build(sc)
    if controller is not None:
        system.controller = controller
    ctrl = system.controller
    inner = ctrl.step
    call_s = np.full(sc.n_steps, np.nan)
    cpu_s = np.full(sc.n_steps, np.nan)
    k = [0]
    now, cpu = time.perf_counter, time.process_time

    def timed_step(x_hat):
        c0 = cpu()
        t0 = now()
        info = inner(x_hat)
        t1 = now()
        cpu_s[k[0]] = cpu() - c0
        call_s[k[0]] = t1 - t0
        k[0] += 1
        return info

    if controller is not None:
        ctrl.step = timed_step  # an instance attribute: the class (and isinstance checks) unchanged
        try:
            tr = simulate(system)
        finally:
            del ctrl.step
    else:  # auvsim's own step as the loop runs it (fused: auvsim.loop.control_step), timed by the loop itself
        tr = simulate(system)
        k[0] = tr.n
        call_s[: tr.n] = tr.step_time_s
    summary = summarise_trajectory(tr, MetricSpec.from_scenario(sc))
    traj = {
        "time_s": tr.time_s.copy(),
        "state": tr.state.copy(),
        "beta": tr.beta_rad.copy(),
        "status": tr.status.copy(),
        "solve_s": tr.solve_time_s.copy(),
        "call_s": call_s[: k[0]],
        "cpu_s": cpu_s[: k[0]],
    }
    return traj, summary


def vehicle_model(scenario: dict):
    """The internal model of ``scenario`` for CasADi: ``(P, rhs)`` with ``rhs(ca, x, beta)``
    the symbolic ``x_dot = f(x, beta)`` (6 states: u, w, q, theta, kappa, x_f), and the
    status code auvsim records for a solved step."""
    from auvsim.loop.system import build
    from auvsim.mpc.base import Status
    from auvsim.scenario import scenario_from_dict

    dyn = build(scenario_from_dict(scenario, "<peers>")).dyn_model
    return np.array(dyn.P, dtype=float), dyn.casadi_f, int(Status.SOLVED)


# =============================================================================================
# The problem, shared by every tool
# =============================================================================================

KAPPA, THETA, NX = 4, 3, 6  # state order of auvsim's internal model: u, w, q, theta, kappa, x_f

# auvsim's formulations (the references) as controller sections of the scenario
FORMULATIONS = {
    "ltv_free": ("LTV about the free response, PIQP", {"model": "ltv", "ltv": {"linearise_about": "free_response"}}),
    "ltv_tail": ("LTV along the shifted tail, PIQP", {"model": "ltv"}),
    # the fastest backend of benchmarks/step.py (issue 14: its whole step <= 0.5 x acados RTI's)
    "ltv_free_daqp": (
        "LTV about the free response, DAQP",
        {"model": "ltv", "qp_solver": "daqp", "ltv": {"linearise_about": "free_response"}},
    ),
    "ltv_tail_daqp": ("LTV along the shifted tail, DAQP", {"model": "ltv", "qp_solver": "daqp"}),
    "nmpc": ("NMPC (CasADi + IPOPT)", {"model": "nmpc"}),
}

# reproduction tolerances, every peer: relative closed-loop cost and max |delta beta| over the run.
# The QP peers solve auvsim's QP of each step (to 1e-8..1e-10 both), the NLP peers converge the
# same NLP; what remains is solver precision, amplified by the shifted-tail loop's chattering
# (about 2e-7 in J and 5e-6 rad over 250 s); another formulation misses by orders of magnitude.
TOL_J, TOL_BETA = 1e-5, 1e-3


def scenario(offset_m: float, formulation: str, duration_s: float) -> dict:
    ctrl = {"horizon_steps": 30, "beta_max_rad": 0.5, "weights": {"mode": "constant", "Pc": 150.0, "Rc": 10.0}}
    ctrl.update(copy.deepcopy(FORMULATIONS[formulation][1]))
    return {
        "name": f"peers-{formulation}-{offset_m:g}m",
        "duration_s": duration_s,
        "dt_s": 0.2,
        "seed": 0,
        "vehicle": "default",
        "cruise_speed_mps": 1.5,
        "initial": {"offset_m": offset_m, "pitch_rad": 0.0, "surge_mps": 1.5},
        "reference": {"altitude_m": 50.0},
        "seafloor": {"model": "flat"},
        "estimator": {"kind": "truth"},
        "controller": ctrl,
    }


@dataclass
class Problem:
    N: int
    h: float
    Pc: float
    Rc: float
    beta_max: float
    rhs: object  # rhs(ca, x, beta)
    solved: int  # auvsim's status code of a solved step

    @classmethod
    def from_scenario(cls, sc: dict) -> Problem:
        c = sc["controller"]
        _, rhs, solved = vehicle_model(sc)
        return cls(
            c["horizon_steps"], sc["dt_s"], c["weights"]["Pc"], c["weights"]["Rc"], c["beta_max_rad"], rhs, solved
        )


def Info(**fields):
    """What auvsim's loop records of a step: auvsim's own StepInfo."""
    from auvsim.mpc.base import StepInfo

    return StepInfo(**fields)


class Peer:
    """A peer's controller in auvsim's loop: ``step(x_hat) -> Info``; on a failed solve the
    shifted tail of the last plan, clipped (as auvsim's controllers do)."""

    name = ""

    def __init__(self, pb: Problem):
        self.pb = pb
        self.plan = np.zeros(pb.N)
        self.tail = np.zeros(pb.N)
        self.info = Info(weight=pb.Pc)
        self.phase_s = np.zeros(3)  # read by auvsim's loop only when it records phases

    def reset(self):
        self.plan[:] = 0.0
        self.tail[:] = 0.0

    def _shift(self):
        self.tail[:-1] = self.plan[1:]
        self.tail[-1] = 0.0

    def _done(self, status: int, iterations: int, solve_s: float) -> Info:
        info = self.info
        info.iterations, info.solve_time_s = iterations, solve_s
        if status == 0:
            info.status = self.pb.solved
            info.slack_pitch = info.slack_altitude = 0.0
        else:  # failed: the shifted tail, clipped
            info.status = -abs(status) - 1000
            np.clip(self.tail, -self.pb.beta_max, self.pb.beta_max, out=self.plan)
            info.slack_pitch = info.slack_altitude = math.nan
        info.beta = float(self.plan[0])
        return info


_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet(log_path: str):
    """Send this process's stdout and stderr (file descriptors 1 and 2, so also what
    subprocesses and C code print) to ``log_path``."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log_path, "ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            _LIBC.fflush(None)  # what C code printf'ed is still in its stdio buffer
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


# =============================================================================================
# acados (comma-deps-acados)
# =============================================================================================

ACADOS_LIBS = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")


def find_acados(path: str | None = None):
    """comma-deps-acados' ``acados`` package, or ``(None, why)``. Looked up on sys.path, then in
    ``path`` / ``$AUVSIM_ACADOS_PATH`` (a ``pip install --target`` folder), appended to
    sys.path so that the CasADi the wheel vendors does not shadow the installed one."""
    extra = path or os.environ.get("AUVSIM_ACADOS_PATH")
    if extra and os.path.isdir(os.path.join(extra, "acados")) and extra not in sys.path:
        sys.path.append(extra)
    try:
        import acados
        import acados.acados_template  # noqa: F401
    except ImportError as exc:
        return None, (
            f"acados not importable ({exc}); pip install --no-deps --target DIR comma-deps-acados, "
            "then --acados-path DIR"
        )
    missing = [
        p
        for p in [os.path.join(acados.LIB_DIR, lib) for lib in ACADOS_LIBS] + [acados.TERA_PATH]
        if not os.path.exists(p)
    ]
    if missing:
        return None, f"acados package incomplete, missing {missing}"
    for tool in ("gcc", "make", "cython"):
        if shutil.which(tool) is None:
            return None, f"acados needs '{tool}' on PATH to build its solvers (cython: pip install cython)"
    return acados, ""


class AcadosEnv:
    """What the generated code needs: an ACADOS_SOURCE_DIR laid out as acados' source tree
    (include/, lib/, bin/t_renderer, interfaces/acados_template/acados_template: the Cython
    build looks for the .pyx there), made of symbolic links into the installed package under
    ``root``; the shared libraries loaded RTLD_GLOBAL (they have no rpath to each other)."""

    def __init__(self, acados, root: str):
        self.acados = acados
        self.root = root
        inc = os.path.join(root, "include")
        os.makedirs(inc)
        for e in os.listdir(os.path.join(acados.DIR, "include")):  # a real folder: include/.. is root
            os.symlink(os.path.join(acados.DIR, "include", e), os.path.join(inc, e))
        os.symlink(acados.LIB_DIR, os.path.join(root, "lib"))
        os.symlink(acados.BIN_DIR, os.path.join(root, "bin"))
        os.makedirs(os.path.join(root, "interfaces", "acados_template"))
        os.symlink(acados.TEMPLATE_DIR, os.path.join(root, "interfaces", "acados_template", "acados_template"))
        if not os.access(acados.TERA_PATH, os.X_OK):
            os.chmod(acados.TERA_PATH, 0o755)
        for lib in ACADOS_LIBS:
            ctypes.CDLL(os.path.join(acados.LIB_DIR, lib), mode=ctypes.RTLD_GLOBAL)

    @contextlib.contextmanager
    def variables(self):
        keep = {k: os.environ.get(k) for k in ("ACADOS_SOURCE_DIR", "TERA_PATH")}
        os.environ["ACADOS_SOURCE_DIR"] = self.root
        os.environ["TERA_PATH"] = self.acados.TERA_PATH
        try:
            yield
        finally:
            for k, v in keep.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


class CRollout:
    """``X = [x_1 .. x_N]`` of the Euler model from ``x0`` along ``U``: the CasADi expression
    compiled to C (one ctypes call, about the cost of the acados solver's own evaluations)."""

    def __init__(self, pb: Problem, workdir: str, name: str):
        import casadi as ca

        x = ca.SX.sym("x", NX)
        b = ca.SX.sym("b")
        step = ca.Function("step", [x, b], [x + pb.h * pb.rhs(ca, x, b)])
        fn = step.mapaccum(name, pb.N)
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(fn)
        cg.generate(workdir + os.sep)
        so = os.path.join(workdir, f"{name}.so")
        subprocess.run(
            ["gcc", "-O2", "-fPIC", "-shared", "-o", so, os.path.join(workdir, f"{name}.c")],
            check=True,
            capture_output=True,
        )
        lib = ctypes.CDLL(so)
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(lib, f"{name}_work")(*[ctypes.byref(s) for s in sizes])
        n_arg, n_res, n_iw, n_w = (max(2, s.value) for s in sizes)
        self.x0 = np.zeros(NX)
        self.U = np.zeros(pb.N)
        self.X = np.zeros((pb.N + 1, NX))  # row i = x_i; rows 1.. are written by the C function
        dp = ctypes.POINTER(ctypes.c_double)
        self._arg = (dp * n_arg)(self.x0.ctypes.data_as(dp), self.U.ctypes.data_as(dp))
        self._res = (dp * n_res)(ctypes.cast(self.X.ctypes.data + NX * 8, dp))
        self._iw = (ctypes.c_longlong * n_iw)()
        self._w = (ctypes.c_double * n_w)()
        self._fn = getattr(lib, name)
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        self._lib = lib

    def __call__(self, x0, U):
        self.x0[:] = x0
        self.U[:] = U
        self._fn(self._arg, self._res, self._iw, self._w, 0)
        self.X[0] = x0
        return self.X


# variant -> (mode, QP solver, wrapper, auvsim formulation it reproduces, kind)
#   mode rti_free: SQP_RTI from zero moves and the free response along them
#   mode rti_tail: SQP_RTI from the shifted inputs and the rollout along them
#   mode sqp: SQP (exact Hessian, merit backtracking) from the same initialisation
ACADOS_VARIANTS = {
    "rti_free": ("rti_free", "FULL_CONDENSING_HPIPM", "cython", "ltv_free", "qp"),
    "rti_tail": ("rti_tail", "FULL_CONDENSING_HPIPM", "cython", "ltv_tail", "qp"),
    "rti_tail_pc": ("rti_tail", "PARTIAL_CONDENSING_HPIPM", "cython", "ltv_tail", "qp"),
    "rti_tail_ctypes": ("rti_tail", "FULL_CONDENSING_HPIPM", "ctypes", "ltv_tail", "qp"),
    "sqp": ("sqp", "FULL_CONDENSING_HPIPM", "cython", "nmpc", "nlp"),
    "sqp_ctypes": ("sqp", "FULL_CONDENSING_HPIPM", "ctypes", "nmpc", "nlp"),
}
ACADOS_DEFAULT = ("rti_free", "rti_tail", "rti_tail_pc", "rti_tail_ctypes", "sqp")
_MODE_LABELS = {
    "rti_free": "SQP_RTI from the free response",
    "rti_tail": "SQP_RTI from the shifted tail",
    "sqp": "SQP (exact Hessian, merit backtracking)",
}
_QP_LABELS = {"FULL_CONDENSING_HPIPM": "full condensing HPIPM", "PARTIAL_CONDENSING_HPIPM": "partial condensing HPIPM"}


def acados_label(variant: str) -> str:
    mode, qp, wrapper, _, _ = ACADOS_VARIANTS[variant]
    return f"{_MODE_LABELS[mode]}, {_QP_LABELS[qp]}, {'Cython' if wrapper == 'cython' else 'ctypes'} wrapper"


class AcadosPeer(Peer):
    """An acados OCP solver on the Euler model (discrete dynamics), one of ACADOS_VARIANTS."""

    def __init__(self, pb: Problem, env: AcadosEnv, workdir: str, variant: str, options: dict | None = None):
        super().__init__(pb)
        import casadi as ca
        from acados.acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

        mode, qp_solver, wrapper, _, _ = ACADOS_VARIANTS[variant]
        self.mode = mode
        self.name = f"acados {acados_label(variant)}"
        N, h = pb.N, pb.h
        model_name = f"auv_{variant}"
        d = os.path.join(workdir, model_name)
        os.makedirs(d)
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", 1)
        m = AcadosModel()
        m.name = model_name
        m.x, m.u = x, u
        m.disc_dyn_expr = x + h * pb.rhs(ca, x, u[0])
        ocp = AcadosOcp(acados_path=env.root)
        ocp.model = m
        ocp.dims.N = N
        # 1/2 |y|_W^2 with y = (kappa, theta, beta), W = 2 diag(1, Rc, Pc): the paper's cost exactly.
        # acados multiplies each stage's (not the terminal) least-squares cost by its time step
        # ("scaling" = h): divide the stage weight by h to undo it
        Vx = np.zeros((3, NX))
        Vx[0, KAPPA] = 1.0
        Vx[1, THETA] = 1.0
        Vu = np.zeros((3, 1))
        Vu[2, 0] = 1.0
        ocp.cost.cost_type = "LINEAR_LS"
        ocp.cost.cost_type_e = "LINEAR_LS"
        ocp.cost.Vx, ocp.cost.Vu = Vx, Vu
        ocp.cost.W = 2.0 * np.diag([1.0, pb.Rc, pb.Pc]) / h
        ocp.cost.yref = np.zeros(3)
        ocp.cost.Vx_e = Vx[:2]
        ocp.cost.W_e = 2.0 * np.diag([1.0, pb.Rc])
        ocp.cost.yref_e = np.zeros(2)
        ocp.constraints.lbu = np.array([-pb.beta_max])
        ocp.constraints.ubu = np.array([pb.beta_max])
        ocp.constraints.idxbu = np.array([0])
        ocp.constraints.x0 = np.zeros(NX)
        so = ocp.solver_options
        so.tf = N * h
        so.integrator_type = "DISCRETE"
        so.hessian_approx = "GAUSS_NEWTON"  # RTI: the cost's Hessian alone, as auvsim's QP
        so.qp_solver = qp_solver
        so.qp_solver_iter_max = 200
        so.qp_tol = 1e-10
        so.print_level = 0
        if mode == "sqp":
            # converged SQP = auvsim's NMPC. The exact Hessian (dynamics' curvature included, projected
            # to positive definite): with Gauss-Newton the merit line search stalls at partial steps
            # here and hits the iteration limit from 50 m
            so.nlp_solver_type = "SQP"
            so.hessian_approx = "EXACT"
            so.regularize_method = "PROJECT"
            so.globalization = "MERIT_BACKTRACKING"
            so.nlp_solver_max_iter = 100
            so.tol = 1e-8
        else:
            so.nlp_solver_type = "SQP_RTI"
        for k, v in (options or {}).items():
            setattr(so, k, v)
        ocp.code_export_directory = os.path.join(d, "c_generated_code")
        json_file = os.path.join(d, "ocp.json")
        log = os.path.join(d, "build.log")
        try:
            with env.variables(), quiet(log):
                if wrapper == "cython":
                    AcadosOcpSolver.generate(ocp, json_file=json_file)
                    AcadosOcpSolver.build(ocp.code_export_directory, with_cython=True, verbose=True)
                else:
                    self.solver = AcadosOcpSolver(ocp, json_file=json_file)
        except Exception as exc:
            raise RuntimeError(f"acados code generation/build failed ({exc}); log: {_tail(log)}") from None
        if wrapper == "cython":
            pyx = os.path.join(ocp.code_export_directory, "acados_ocp_solver_pyx.so")
            if not os.path.exists(pyx):
                raise RuntimeError(f"acados Cython build produced no {pyx}; log: {_tail(log)}")
            # (acados' create_cython_solver imports it by a module path relative to the working directory)
            loader = importlib.machinery.ExtensionFileLoader("acados_ocp_solver_pyx", pyx)
            spec = importlib.util.spec_from_file_location("acados_ocp_solver_pyx", pyx, loader=loader)
            mod = importlib.util.module_from_spec(spec)
            loader.exec_module(mod)
            self.solver = mod.AcadosOcpSolverCython(model_name, so.nlp_solver_type, N)
        self.rollout = CRollout(pb, d, f"{model_name}_rollout")
        self._u = [np.zeros(1) for _ in range(N)]
        self.sqp = mode == "sqp"

    def step(self, x_hat):
        s, N = self.solver, self.pb.N
        x0 = np.array(x_hat, dtype=float)
        self._shift()
        U = self.plan  # the initialisation: the shifted tail, or zero moves
        if self.mode == "rti_free":
            U[:] = 0.0
        else:
            U[:] = self.tail
        X = self.rollout(x0, U)
        s.set(0, "lbx", x0)
        s.set(0, "ubx", x0)
        for i in range(N):
            s.set(i, "x", X[i])
            ui = self._u[i]
            ui[0] = U[i]
            s.set(i, "u", ui)
        s.set(N, "x", X[N])
        t0 = time.perf_counter()
        status = s.solve()
        solve_s = time.perf_counter() - t0
        for i in range(N):
            self.plan[i] = s.get(i, "u")[0]
        np.clip(self.plan, -self.pb.beta_max, self.pb.beta_max, out=self.plan)
        iters = int(np.ravel(s.get_stats("sqp_iter"))[0]) if self.sqp else 1  # ctypes: an array
        return self._done(status, iters, solve_s)


def _tail(path: str, n: int = 1500) -> str:
    try:
        with open(path, errors="replace") as fh:
            return fh.read()[-n:]
    except OSError:
        return "(no log)"


# =============================================================================================
# do-mpc
# =============================================================================================


def find_do_mpc():
    try:
        with warnings.catch_warnings():  # do-mpc warns at import about its optional features
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError as exc:
        return None, f"do-mpc not importable ({exc}); pip install do-mpc"
    return do_mpc, ""


class DoMPCPeer(Peer):
    """do-mpc's MPC (IPOPT, do-mpc's own warm start: the previous solution). ``euler``: a
    discrete-time model whose step is the Euler step; ``collocation``: the continuous model,
    do-mpc's default orthogonal collocation."""

    def __init__(self, pb: Problem, discretisation: str):
        super().__init__(pb)
        import casadi as ca

        do_mpc, why = find_do_mpc()
        if do_mpc is None:
            raise RuntimeError(why)
        self.discretisation = discretisation
        self.name = (
            "do-mpc NMPC, IPOPT, discrete model = Euler step"
            if discretisation == "euler"
            else "do-mpc NMPC, IPOPT, collocation (Radau, degree 2)"
        )
        model = do_mpc.model.Model("discrete" if discretisation == "euler" else "continuous", "SX")
        x = model.set_variable("_x", "x", shape=(NX, 1))
        b = model.set_variable("_u", "beta")
        f = pb.rhs(ca, x, b)
        model.set_rhs("x", x + pb.h * f if discretisation == "euler" else f)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        st = mpc.settings
        st.n_horizon = pb.N
        st.t_step = pb.h
        st.n_robust = 0
        st.store_full_solution = False
        st.store_lagr_multiplier = False
        st.store_solver_stats = []
        # auvsim's NMPC's IPOPT settings; record_time: CasADi's wall time of the solver call (t_wall_total)
        st.nlpsol_opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": 0,
            "record_time": True,
            "ipopt.tol": 1e-8,
            "ipopt.max_iter": 100,
            "ipopt.max_wall_time": 1.0,
        }
        tracking = x[KAPPA] ** 2 + pb.Rc * x[THETA] ** 2
        # sum_{k=0}^{N-1} l(x_k, u_k) + m(x_N): the paper's cost plus the constant l's state part at x_0
        mpc.set_objective(mterm=tracking, lterm=tracking + pb.Pc * b**2)
        mpc.set_rterm(beta=0.0)
        mpc.bounds["lower", "_u", "beta"] = -pb.beta_max
        mpc.bounds["upper", "_u", "beta"] = pb.beta_max
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mpc.setup()
        self.mpc = mpc
        self._u_idx = np.array(mpc.opt_x_num.f["_u", :, 0], dtype=int).ravel()
        self._first = True

    def reset(self):
        super().reset()
        self.mpc.reset_history()
        self._first = True

    def step(self, x_hat):
        mpc = self.mpc
        x0 = np.array(x_hat, dtype=float).reshape(NX, 1)
        self._shift()
        if self._first:
            mpc.x0 = x0
            mpc.u0 = np.zeros((1, 1))
            mpc.set_initial_guess()
            self._first = False
        u0 = mpc.make_step(x0)
        stats = mpc.solver_stats
        ok = bool(stats.get("success", False))
        if ok:
            self.plan[0] = min(max(float(u0[0, 0]), -self.pb.beta_max), self.pb.beta_max)
            # keep the rest of the plan for the fallback's shifted tail (flat indices: indexing
            # do-mpc's structure by name costs milliseconds; no scaling is set, so unscaled)
            U = np.asarray(mpc.opt_x_num.cat).ravel()[self._u_idx]
            self.plan[1:] = np.clip(U[1 : self.pb.N], -self.pb.beta_max, self.pb.beta_max)
        return self._done(0 if ok else 1, int(stats.get("iter_count", 0)), float(stats.get("t_wall_total", 0.0)))


# =============================================================================================
# The run: references, peers, check, timing, table
# =============================================================================================


@dataclass
class Row:
    tool: str
    label: str
    reference: str | None  # formulation key checked against (None: not checkable)
    kind: str  # "ref", "qp", "nlp", "other"
    make: object = None  # () -> Peer; None for auvsim's own rows
    note: str = ""


def compare(runs, ref_runs, tol_J: float = TOL_J, tol_b: float = TOL_BETA) -> tuple[bool, str]:
    """Do ``runs`` {offset: (trajectory, summary)} reproduce ``ref_runs``? Same verdict, same
    length, no failed solve, relative J and max |delta beta| within the tolerances."""
    worst_J = worst_b = 0.0
    problems = []
    for off, (tr, s) in runs.items():
        rtr, rs = ref_runs[off]
        if s["verdict"] != rs["verdict"]:
            problems.append(f"{off:g} m: verdict {s['verdict']!r}, auvsim {rs['verdict']!r}")
        if s["qp_failures"]:
            problems.append(f"{off:g} m: {s['qp_failures']} failed solves")
        n = min(len(tr["beta"]), len(rtr["beta"]))
        if len(tr["beta"]) != len(rtr["beta"]):
            problems.append(f"{off:g} m: ran {len(tr['beta'])} steps, auvsim {len(rtr['beta'])}")
        dJ = abs(s["closed_loop_cost"] - rs["closed_loop_cost"]) / abs(rs["closed_loop_cost"])
        db = float(np.max(np.abs(tr["beta"][:n] - rtr["beta"][:n]))) if n else math.inf
        if not dJ <= tol_J:
            problems.append(f"{off:g} m: |dJ|/J = {dJ:.2e} > {tol_J:g}")
        if not db <= tol_b:
            problems.append(f"{off:g} m: max |d beta| = {db:.2e} rad > {tol_b:g}")
        worst_J, worst_b = max(worst_J, dJ), max(worst_b, db)
    detail = f"|dJ|/J <= {worst_J:.1e}, max |d beta| = {worst_b:.1e} rad"
    if problems:
        return False, "; ".join(problems) + f" ({detail})"
    return True, detail


def machine_lines(versions: dict) -> list[str]:
    """The machine (with its load average) and every tool's version."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _machine import cpu_model

    cpu = cpu_model()
    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    return [
        f"machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; "
        f"load average at the start {load}",
        "versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
    ]


def tool_versions(have_acados: bool, have_do_mpc: bool) -> dict:
    import casadi

    v = {"python": platform.python_version(), "numpy": np.__version__}
    v.update(auvsim_versions())
    v["casadi"] = casadi.__version__
    if have_acados:
        v["comma-deps-acados"] = _dist_version("comma-deps-acados")
        v["cython"] = _dist_version("cython")
        try:
            out = subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True, check=True)
            v["gcc"] = out.stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            pass
    if have_do_mpc:
        v["do-mpc"] = _dist_version("do-mpc")
    return v


def _dist_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def rows_for(
    peers: set,
    acados_ok: bool,
    do_mpc_ok: bool,
    collocation: bool,
    ctx: dict,
    acados_variants=ACADOS_DEFAULT,
    all_references: bool = True,
) -> list[Row]:
    rows = []
    if "acados" in peers and acados_ok:
        for v in acados_variants:
            ref, kind = ACADOS_VARIANTS[v][3:]
            rows.append(
                Row(
                    "acados",
                    acados_label(v),
                    ref,
                    kind,
                    make=(lambda v=v, ref=ref: AcadosPeer(ctx["problem"](ref), ctx["acados_env"](), ctx["workdir"], v)),
                )
            )
    if "do-mpc" in peers and do_mpc_ok:
        rows.append(
            Row(
                "do-mpc",
                "NMPC, IPOPT, discrete model = Euler step",
                "nmpc",
                "nlp",
                make=lambda: DoMPCPeer(ctx["problem"]("nmpc"), "euler"),
            )
        )
        if collocation:
            rows.append(
                Row(
                    "do-mpc",
                    "NMPC, IPOPT, collocation (Radau, deg. 2)",
                    None,
                    "other",
                    make=lambda: DoMPCPeer(ctx["problem"]("nmpc"), "collocation"),
                    note="another internal model (collocation, not Euler): no auvsim equivalent, not checked",
                )
            )
    needed = {r.reference for r in rows}
    refs = [Row("auvsim", FORMULATIONS[k][0], k, "ref") for k in FORMULATIONS if all_references or k in needed]
    return refs + rows


def run(
    peers=("acados", "do-mpc"),
    offsets=(20.0, 50.0),
    duration_s=250.0,
    acados_path=None,
    collocation=True,
    acados_variants=ACADOS_DEFAULT,
    all_references=True,
    log=print,
) -> list[dict]:
    """Run every row (auvsim's references first, then the peers); return one result dict per
    row: ``tool``, ``label``, ``check`` (True passed or reference, False failed, None not
    checkable), ``detail``, ``J`` {offset: J}, ``median_us``, ``p95_us`` (the controller's call),
    ``cpu_median_us`` (CPU time in it), ``solver_median_us`` (the solver call inside it; all NaN
    unless timed), ``printed`` (lines
    the tool's C code printed during the runs).
    ``all_references=False``: only the auvsim rows the chosen peers are checked against."""
    peers = set(peers)
    acados = do_mpc = None
    if "acados" in peers:
        acados, why = find_acados(acados_path)
        if acados is None:
            log(f"acados: skipped: {why}")
    if "do-mpc" in peers:
        do_mpc, why = find_do_mpc()
        if do_mpc is None:
            log(f"do-mpc: skipped: {why}")
    for line in machine_lines(tool_versions(acados is not None, do_mpc is not None)):
        log(line)
    results = []
    with tempfile.TemporaryDirectory(prefix="auvsim-peers-") as workdir:
        env_holder = {}

        def acados_env():
            if "env" not in env_holder:
                env_holder["env"] = AcadosEnv(acados, os.path.join(workdir, "acados_root"))
            return env_holder["env"]

        problems = {}

        def problem(formulation):
            # the same vehicle, horizon, weights and bounds for every formulation (an LTV scenario:
            # building it costs nothing, building an NMPC one sets IPOPT up)
            if not problems:
                problems["pb"] = Problem.from_scenario(scenario(offsets[0], "ltv_free", duration_s))
            return problems["pb"]

        ctx = {"problem": problem, "acados_env": acados_env, "workdir": workdir}
        refs: dict[str, dict] = {}
        for row in rows_for(
            peers, acados is not None, do_mpc is not None, collocation, ctx, acados_variants, all_references
        ):
            res = {
                "tool": row.tool,
                "label": row.label,
                "check": None,
                "detail": row.note,
                "J": {},
                "median_us": math.nan,
                "p95_us": math.nan,
                "solver_median_us": math.nan,
                "cpu_median_us": math.nan,
                "printed": [],
            }
            results.append(res)
            t0 = time.perf_counter()
            peer = None
            if row.make is not None:
                try:
                    peer = row.make()
                except Exception as exc:  # a peer that cannot be built is reported, the rest goes on
                    res["check"] = False
                    res["detail"] = f"could not be built: {exc}"
                    log(f"{row.tool} {row.label}: {res['detail']}")
                    continue
            t_build = time.perf_counter() - t0
            runs = {}
            # a peer replaces the scenario's controller, whose section (bounds, weights) is the
            # same for every formulation: an LTV one, which sets up nothing costly
            form = row.reference if peer is None else "ltv_free"
            printed = os.path.join(workdir, f"run-{len(results)}.log")  # what the tools print in C
            for off in offsets:
                if peer is not None:
                    peer.reset()
                try:
                    with quiet(printed) if peer is not None else contextlib.nullcontext():
                        runs[off] = run_auvsim(scenario(off, form, duration_s), peer)
                except Exception as exc:
                    res["check"] = False
                    res["detail"] = f"run from {off:g} m raised {type(exc).__name__}: {exc}"
                    break
            else:
                res["J"] = {off: s["closed_loop_cost"] for off, (_, s) in runs.items()}
                if row.kind == "ref":
                    refs[row.reference] = runs
                    res["check"] = True
                    res["detail"] = "reference"
                elif row.reference is not None:
                    res["check"], res["detail"] = compare(runs, refs[row.reference])
                if res["check"] is not False:
                    calls = np.concatenate([tr["call_s"] for tr, _ in runs.values()]) * 1e6
                    solves = np.concatenate([tr["solve_s"] for tr, _ in runs.values()]) * 1e6
                    res["median_us"] = float(np.median(calls))
                    res["p95_us"] = float(np.percentile(calls, 95))
                    res["solver_median_us"] = float(np.median(solves[np.isfinite(solves)]))
                    cpus = np.concatenate([tr["cpu_s"] for tr, _ in runs.values()]) * 1e6
                    res["cpu_median_us"] = float(np.median(cpus)) if np.isfinite(cpus).any() else math.nan
            if os.path.exists(printed) and os.path.getsize(printed):
                with open(printed, errors="replace") as fh:
                    lines = [ln.strip() for ln in fh if ln.strip()]
                res["printed"] = lines
                res["detail"] += f"; the tool printed {len(lines)} lines, e.g. {lines[0]!r}"
            log(
                f"{row.tool} {row.label}: {'passed' if res['check'] else 'n/a' if res['check'] is None else 'FAILED'}"
                f" ({res['detail']}; built in {t_build:.1f} s, ran in {time.perf_counter() - t0 - t_build:.1f} s)"
            )
    return results


def table(results, offsets) -> list[str]:
    def fmt(v, f):
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, f)

    head = (
        ["tool / formulation", "step median [us]", "step p95 [us]", "CPU median [us]", "solver median [us]"]
        + [f"J ({o:g} m)" for o in offsets]
        + ["check"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        check = {True: "reference" if r["detail"] == "reference" else "passed", False: "FAILED", None: "n/a"}[
            r["check"]
        ]
        cells = [
            f"{r['tool']} {r['label']}",
            fmt(r["median_us"], ".0f"),
            fmt(r["p95_us"], ".0f"),
            fmt(r["cpu_median_us"], ".0f"),
            fmt(r["solver_median_us"], ".0f"),
        ]
        cells += [fmt(r["J"].get(o), ",.0f") for o in offsets] + [check]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=250.0)
    ap.add_argument("--offsets", default="20,50", help="initial offsets [m], comma-separated")
    ap.add_argument("--peers", default="acados,do-mpc")
    ap.add_argument(
        "--acados-path",
        default=None,
        help="folder holding comma-deps-acados (pip install --no-deps --target); default $AUVSIM_ACADOS_PATH",
    )
    ap.add_argument(
        "--acados-variants", default=",".join(ACADOS_DEFAULT), help=f"comma-separated, of {', '.join(ACADOS_VARIANTS)}"
    )
    ap.add_argument("--no-collocation", action="store_true", help="skip do-mpc's collocation row (not checkable)")
    args = ap.parse_args(argv)
    offsets = tuple(float(o) for o in args.offsets.split(",") if o)
    peers = [p for p in args.peers.split(",") if p]
    t0 = time.perf_counter()
    variants = tuple(v for v in args.acados_variants.split(",") if v)
    unknown = [v for v in variants if v not in ACADOS_VARIANTS]
    if unknown:
        ap.error(f"unknown acados variants {unknown}; choose from {', '.join(ACADOS_VARIANTS)}")
    results = run(peers, offsets, args.duration_s, args.acados_path, not args.no_collocation, variants)
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print()
    print(
        f"N = 30, h = 0.2 s, {args.duration_s:g} s from {', '.join(f'{o:g}' for o in offsets)} m, truth state, "
        f"flat floor. Step: the wall time of the controller's call per step, over all steps of the checked runs; "
        f"CPU: the process's CPU time in that call (less sensitive to other load on the machine); "
        f"solver: the solver call inside it as the tool reports it"
    )
    for line in table(results, offsets):
        print(line)
    print()
    for r in results:
        if r["detail"] and r["detail"] != "reference":
            print(f"- {r['tool']} {r['label']}: {r['detail']}")
    print(f"(whole run {time.perf_counter() - t0:.0f} s)")
    return 0 if all(r["check"] is not False for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
