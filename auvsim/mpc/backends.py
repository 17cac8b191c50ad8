"""The QP backend of ``controller.qp_solver``: PIQP (:mod:`auvsim.mpc.piqp_backend`) or DAQP
(:mod:`auvsim.mpc.daqp_backend`), imported when asked for (DAQP is optional)."""

from __future__ import annotations


def qp_backend(name: str):
    """The QP backend class of ``controller.qp_solver`` (PIQP, or DAQP if installed)."""
    if name == "daqp":
        from .daqp_backend import DaqpQP

        return DaqpQP
    from .piqp_backend import DenseQP

    return DenseQP


def qp_available(name: str) -> str | None:
    """None if the backend can run here, else why not."""
    if name == "daqp":
        from .daqp_backend import daqp_version

        return None if daqp_version() else "qp_solver 'daqp' needs DAQP, which is not installed; pip install 'auvsim[daqp]'"
    return None
