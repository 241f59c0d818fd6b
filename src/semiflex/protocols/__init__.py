"""What is done to a network: shear measurements, strain sweeps, nonlinear stiffening, mesh
convergence, creep and oscillatory rheology, and the Chapter 4–5 measurements of composite and
nematic networks (:mod:`~semiflex.protocols.composite`, :mod:`~semiflex.protocols.nematic`)."""
