"""The small scenario several test files run (a 4 s flat-floor LTI dive: a case costs a few
hundredths of a second), in one place: ``BASE`` (also the validation tests' minimal scenario and
the report tests' scenarios, each under its own name) and ``SMALL``, the real-process tests' (with
a short hold). Tests copy it before changing it (``yaml`` round trip or ``dict(SMALL, ...)``): it
is shared by every test file of a worker process."""

BASE = {
    "name": "small",
    "duration_s": 4.0,
    "dt_s": 0.2,
    "seed": 1,
    "initial": {"offset_m": 5.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
}
# the real-process tests' scenario: the verdict held for 1 s (a 4 s run can converge)
SMALL = dict(BASE, metrics={"hold_s": 1.0})
