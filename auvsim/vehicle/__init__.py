"""The vehicle: its state layout, parameter files, equations (eqs. 1-21) and trim.

=====================  ===========================================================
module                 holds
=====================  ===========================================================
``state``              the state vector's names, units and indices
``params``             the REMUS 100 vehicle file schema, loading, scaling
``models``             the registry of vehicle models (``vehicle.model``)
``remus100``, ``dsrv``  the built-in models' equations (``rates``) and trim
``composed``           a model's states composed with the paper's (the layout, the composition)
``codegen``            compiled kernels generated from a model's equations, cached per model
``paramtree``          a model's parameters as data: their float leaves and structure
``pysource``           CasADi's instruction list as the kernels' Python (and numba) source
``dynamics``           :class:`Dynamics`: a model at one set of parameters, the trim
``default``            the default vehicle in one call (its ``Dynamics``, trim propeller and state)
=====================  ===========================================================
"""

from ..core.lazy import lazy_attributes
from ..core.specs import Finite, NonNeg, Pos, Spec
from .models import VEHICLES, Quantity, VehicleModel, register
from .params import (
    VehicleError,
    VehicleParams,
    VehicleSpec,
    default_vehicle_text,
    load_vehicle,
    read_vehicle_file,
    validated,
    vehicle_from_dict,
)
from .state import IK, IQ, ITH, IU, IW, IXF, NX, STATE_NAMES, STATE_UNITS

# what a vehicle model of one's own needs, from this one place (docs/vehicles.md, a vehicle of your own):
# VehicleModel, Quantity, register; Spec, Pos, Finite, NonNeg; read_vehicle_file, validated, VehicleError
__all__ = [
    "VEHICLES",
    "Quantity",
    "VehicleModel",
    "register",
    "Dynamics",
    "trim_state_of",
    "trimmed",
    "trim_propeller",
    "trim_state",
    "trim_residual",
    "VehicleError",
    "VehicleParams",
    "VehicleSpec",
    "default_vehicle_text",
    "load_vehicle",
    "vehicle_from_dict",
    "IK",
    "IQ",
    "ITH",
    "IU",
    "IW",
    "IXF",
    "NX",
    "STATE_NAMES",
    "STATE_UNITS",
    "Spec",
    "Pos",
    "Finite",
    "NonNeg",
    "read_vehicle_file",
    "validated",
]

# the compiled dynamics (numba) load when first asked for: a command that only reads files or
# refuses its input (``auvsim report``, a bad scenario) does not pay for them (about 0.3 s)
__getattr__ = lazy_attributes(
    __name__,
    {
        **dict.fromkeys(("Dynamics", "trim_state_of", "trimmed"), "dynamics"),
        **dict.fromkeys(("trim_propeller", "trim_state", "trim_residual"), "default"),
    },
)
