"""Toy plug-ins for auvsim: each module defines one and ends with its one ``register`` line."""
