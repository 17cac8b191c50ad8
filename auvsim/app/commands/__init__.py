"""The commands of ``auvsim``, one module per command or group of commands: owns what each command
takes (its options and their checks) and what it prints; the work is the library's.

=====================  ======================================================================
module                 owns
=====================  ======================================================================
:mod:`.run`            ``auvsim run``
:mod:`.sweep`          ``auvsim sweep``
:mod:`.report`         ``auvsim report``
:mod:`.catalog`        ``auvsim schema``, ``auvsim scenarios``, ``auvsim vehicles``
:mod:`.validate`       ``auvsim validate``
:mod:`.cache`          ``auvsim cache info|clear``
=====================  ======================================================================

The Typer application that registers them, the ``tune`` command and the entry point are
:mod:`auvsim.app.cli`; the options they share are :mod:`auvsim.app.options`, the error mapping
and the consoles :mod:`auvsim.app.guard`. Each module imports typer and the standard library
only when imported (``auvsim --help`` reads no more); a command imports its work when it runs.
"""
