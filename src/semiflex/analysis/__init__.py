"""Analyses of networks and their deformations; they read results and never drive solvers
except through the documented measurement entry points."""
