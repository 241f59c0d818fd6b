"""Network configurations shared by several test files (TOML text, parsed by semiflex.config)."""

#: a 4 μm box of 2 μm F-actin-like filaments at L/λ = 4, pins: about a second to build and shear
TINY_TOML = """
seed = 1
[box]
W = 4.0
[[species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = { kind = "mono", L = 2.0 }
density = { L_over_lambda = 4.0 }
[crosslinks]
mode = "pin"
"""
