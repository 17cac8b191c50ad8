"""The base every layer may use: errors, compiled kernels, interrupts, lazy package names, numerics
platform, registries' counter, safe text and YAML, chi-square quantiles."""
