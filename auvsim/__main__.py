"""``python -m auvsim``: owns nothing but the call of the command (:func:`auvsim.app.cli.main`)."""

from .app.cli import main

main()
