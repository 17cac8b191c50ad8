"""Model predictive control with a linear internal model (eqs. 23-30, algorithm 4.1)."""

from .controller import MPC, StepInfo

__all__ = ["MPC", "StepInfo"]
