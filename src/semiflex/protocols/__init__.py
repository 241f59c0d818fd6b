"""What is done to a network: strain sweeps (and, later, creep and oscillation)."""
