"""auvsim: model predictive control of an underwater vehicle following the sea floor."""

__version__ = "0.1.0"
