"""The "real world" the controller acts on: the plant (eqs. 1-17 integrated) and its sensors (eq. 18)."""
