"""Equilibrium and linear response: the exact linear response (:mod:`~semiflex.solve.response`),
the Newton and L-BFGS-B minimisers (:mod:`~semiflex.solve.minimize`), stress control
(:mod:`~semiflex.solve.stress`) and the factorisation service (:mod:`~semiflex.solve.linalg`).
Importing the package loads none of them."""

#: how a shear modulus is measured (:func:`semiflex.protocols.measure.measure_shear`, the
#: ``[shear]`` table, the ``linear`` study task): the exact linear response, or the energy
#: modulus of a finite strain relaxed by Newton or by L-BFGS-B (the dissertation's method)
SHEAR_METHODS = ("linear", "newton", "lbfgsb")
