"""``auvsim tune``: the controller's weights searched against the region of attraction, the
settling time and the oscillation at once, as a Pareto front (issue 36).

One module per job: :mod:`.command` (the Typer command and its work), :mod:`.spec` (what is
searched, the objectives, the checks before any case runs), :mod:`.study` (the optuna study in its
file: its checks, its record, the sampler), :mod:`.trials` (each trial a sweep run by the sweep's
own driver and executors, a batch of trials side by side, resume), :mod:`.cost` (the cost up
front), :mod:`.report` (the front, its table, the export of a trial's scenario).
"""
