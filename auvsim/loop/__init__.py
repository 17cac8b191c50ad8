"""The closed loop (algorithm 4.1): the system built from a scenario, one control step, the work
between steps, and the simulation that runs them."""
