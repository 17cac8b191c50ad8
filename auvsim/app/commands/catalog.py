"""What auvsim knows, listed: owns ``auvsim schema`` (the JSON Schema of scenario and vehicle
files), ``auvsim scenarios`` (the shipped scenarios) and ``auvsim vehicles`` (the vehicle models,
their states, inputs and sources).
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from ..guard import out
from ..options import SchemaKind


def schema(
    kind: Annotated[SchemaKind, typer.Argument(help="scenario or vehicle.")] = "scenario",
):
    """Print the JSON Schema of scenario (or vehicle) files, for editors and validators."""
    import json

    from ..validate import json_schema

    sys.stdout.write(json.dumps(json_schema(kind), indent=2) + "\n")


def scenarios():
    """List the scenarios that ship with auvsim (auvsim run NAME runs one from any directory)."""
    from ..builtin import builtin_scenarios, description

    for name, path in builtin_scenarios().items():
        out.print(f"{name}: {description(path)}", highlight=False, markup=False, soft_wrap=True)


def vehicles():
    """List the vehicle models (vehicle: {model: NAME}) with their states, inputs and sources."""
    from ...core import registry
    from ...vehicle.blame import describe, symbols_refuse_float
    from ...vehicle.composed import Layout, reads_absolute_pitch
    from ...vehicle.models import VEHICLES

    registry.discover()

    def say(text):
        out.print(text, highlight=False, markup=False, soft_wrap=True)

    for m in VEHICLES.values():
        say(f"{m.name}: {m.title}")
        for what, items in (("state", m.states), ("input", m.inputs)):
            for q in items:
                say(f"  {what} {q.name} [{q.unit}]: {q.meaning}")
        unknown = ""
        try:  # the floor angle is a state when the equations read the pitch: found from the default parameters
            with symbols_refuse_float():
                lay = Layout(
                    m,
                    m.rates is not None
                    and (
                        m.floor_angle
                        if m.floor_angle is not None
                        else reads_absolute_pitch(m, m.load("default", None)[0])
                    ),
                )
        except Exception as exc:  # noqa: BLE001 - a plug-in whose default file cannot be read is still listed
            lay = Layout(m)
            probs = getattr(exc, "problems", None)
            why = (
                f"{probs[0]}{f' and {len(probs) - 1} more' if len(probs) > 1 else ''}"
                if probs
                else describe(exc, m, 'its load("default", None) or rates') or f"{type(exc).__name__}: {exc}"
            )
            unknown = (
                f"; whether theta_floor is a state is not known: its default parameters cannot be evaluated ({why})"
            )
        floor = "; theta_floor, the floor angle theta*, which its equations need" if "theta_floor" in lay.names else ""
        held = "".join(f"; {r} held at {'cruise_speed_mps' if r == 'u' else '0'}" for r in lay.constant_roles)
        say(
            f"  state vector: {', '.join(f'{n} [{u}]' for n, u in zip(lay.names, lay.units))} (auvsim's: theta, the "
            f"pitch relative to the floor, eq. 15; kappa, the tracking error, eq. 17; x_f, the sea-floor filter, "
            f"eq. 13{floor}{held}{unknown})"
        )
        defaults = [
            f"cruise_speed_mps {m.cruise_speed_mps:g}" if m.cruise_speed_mps is not None else "",
            f"controller.beta_max_rad {m.input_bound:.6g}" if m.input_bound is not None else "",
        ]
        if any(defaults):
            say(f"  defaults: {', '.join(d for d in defaults if d)}")
        for src in m.sources:
            say(f"  source: {src}")
