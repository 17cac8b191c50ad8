"""The vehicle: its state layout, parameter files, equations (eqs. 1-21) and trim.

=====================  ===========================================================
module                 holds
=====================  ===========================================================
``state``              the state vector's names, units and indices
``params``             the vehicle file schema, loading, the packed parameter vector
``equations``          the equations and Jacobians, written once (compiled kernels)
``symbolic``           the same equations on CasADi symbols (for NMPC)
``dynamics``           :class:`Dynamics` at one propeller speed, the trim
``models``             the registry of vehicle models (``vehicle.model``)
=====================  ===========================================================
"""

from ..core.lazy import lazy_attributes
from .models import VEHICLES, Quantity, VehicleModel, register
from .params import VehicleError, VehicleParams, VehicleSpec, default_vehicle_text, load_vehicle, vehicle_from_dict
from .state import IK, IQ, ITH, IU, IW, IXF, NX, STATE_NAMES, STATE_UNITS

__all__ = ["VEHICLES", "Quantity", "VehicleModel", "register", "Dynamics", "trim_propeller", "trim_residual", "trim_state", "VehicleError", "VehicleParams", "VehicleSpec",
           "default_vehicle_text", "load_vehicle", "vehicle_from_dict", "IK", "IQ", "ITH", "IU", "IW", "IXF", "NX",
           "STATE_NAMES", "STATE_UNITS"]

# the compiled equations (numba) load when first asked for: a command that only reads files or
# refuses its input (``auvsim report``, a bad scenario) does not pay for them (about 0.3 s)
__getattr__ = lazy_attributes(__name__, dict.fromkeys(("Dynamics", "trim_propeller", "trim_residual", "trim_state"),
                                                    "dynamics"))
