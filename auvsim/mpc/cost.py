"""The cost of eqs. (23)/(28) in one place: state weights Q, input weight P_c (constant or
eq. 30), input-rate weight and soft-bound slack penalty. The condensed QP (which minimises
J / 2, every term halved), NMPC (which minimises J) and the summary's closed-loop cost all read
it from here.

    J = sum_{i=1..N} x_i' Q x_i + sum_{i=0..N-1} P_c beta_i^2 + w_d (beta_i - beta_{i-1})^2
        + sum_j (w_s s_j + w_s s_j^2),     Q = diag(0, 0, 0, R_c, 1, 0)

Eqs. (29)-(30) are read with kappa the tracking error (the state of eq. 17): the
state-dependent weight ``P_c = a kappa_hat^2 + b`` grows with the distance from the
reference, so the controller moves the rudder gently far from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..vehicle.state import IK, ITH


@dataclass(frozen=True)
class Cost:
    """The weights of the MPC cost; built from a scenario's ``controller.weights`` and
    ``controller.state_bounds`` by :meth:`from_spec`."""

    Rc: float  # weight on theta^2 [1/rad^2 relative to kappa's 1/m^2]
    mode: str  # "constant" | "state_dependent"
    Pc: float  # constant input weight
    a: float  # eq. (30)
    b: float  # eq. (30)
    dbeta: float = 0.0  # input-rate weight w_d
    slack_weight: float = 1e4  # w_s, linear and quadratic, per slack

    @classmethod
    def from_spec(cls, weights, state_bounds=None) -> Cost:
        """The cost of ``controller.weights`` (and the slack weight of ``controller.state_bounds``)."""
        sw = 1e4 if state_bounds is None else float(state_bounds.slack_weight)
        return cls(
            float(weights.Rc),
            weights.mode,
            float(weights.Pc),
            float(weights.a),
            float(weights.b),
            float(weights.dbeta),
            sw,
        )

    @property
    def state_index(self) -> np.ndarray:
        """Indices of the weighted states, in the order the sums are taken (kappa, theta)."""
        return np.array([IK, ITH], dtype=np.int64)

    @property
    def state_weight(self) -> np.ndarray:
        """The diagonal of Q at :attr:`state_index`."""
        return np.array([1.0, self.Rc])

    def input_weight(self, kappa_hat: float) -> float:
        """P_c: constant, or ``a kappa_hat^2 + b`` (eq. 30): :func:`auvsim.mpc.condensed.input_weight`."""
        from .condensed import input_weight

        return float(input_weight(self.mode == "state_dependent", self.Pc, self.a, self.b, float(kappa_hat)))

    def gamma_q_gamma(self, G: np.ndarray) -> np.ndarray:
        """``Gamma' Q Gamma`` (N, N) for sensitivities ``G`` (N, n, N) (dense; once per LTI run)."""
        out = None
        for j, w in zip(self.state_index, self.state_weight):
            Gj = G[:, j, :]
            term = Gj.T @ Gj if w == 1.0 else w * (Gj.T @ Gj)
            out = term if out is None else out + term
        return out

    def slack_penalty(self, s):
        """``w_s (s + s^2)`` of one slack (numbers or CasADi symbols)."""
        return self.slack_weight * (s + s * s)

    def slack_qp_terms(self) -> tuple[float, float]:
        """The penalty's share of the condensed QP, ``1/2 H s^2 + c s`` with ``(H, c) = (w_s,
        w_s / 2)``: the QP's objective ``1/2 z'Hz + c'z`` is half of J (its input block is
        ``Gamma'Q Gamma + P_c I``, half the Hessian of J), so the slacks enter at half weight too,
        ``w_s (s + s^2) / 2``, and the QP and NMPC (which minimises J) weigh a slack against the
        tracking alike."""
        return self.slack_weight, 0.5 * self.slack_weight

    def stage_state(self, x):
        """``x' Q x`` of one predicted state (numbers or CasADi symbols)."""
        return x[IK] ** 2 + self.Rc * x[ITH] ** 2


def closed_loop_cost(Rc: float, state: np.ndarray, beta: np.ndarray, weight: np.ndarray) -> float:
    """The paper's J (eq. 28) accumulated over a run on the true ``state`` (n, 6), with the
    input weight each step used and R_c ``Rc`` (non-finite entries skipped)."""
    kap, th = state[:, IK], state[:, ITH]
    okb = np.isfinite(beta) & np.isfinite(weight)
    return float(
        np.sum(kap[np.isfinite(kap)] ** 2)
        + Rc * np.sum(th[np.isfinite(th)] ** 2)
        + np.sum(weight[okb] * beta[okb] ** 2)
    )
