"""The small scenario several real-process test files run (a 4 s flat-floor LTI dive: a case costs a
few hundredths of a second), in one place. Tests copy it before changing it (``yaml`` round trip or
``dict(SMALL, ...)``): it is shared by every test file of a worker process."""

SMALL = {
    "name": "small",
    "duration_s": 4.0,
    "dt_s": 0.2,
    "seed": 1,
    "initial": {"offset_m": 5.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
    "metrics": {"hold_s": 1.0},
}
