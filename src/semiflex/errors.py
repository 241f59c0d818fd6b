"""Exception hierarchy. Every error semiflex raises on purpose derives from SemiflexError."""


class SemiflexError(Exception):
    """Base class of all semiflex errors."""


class InputError(SemiflexError, ValueError):
    """A parameter or a user-supplied file is invalid. The message names the field and the reason."""


class ConfigError(InputError):
    """A TOML/JSON configuration is malformed or has an unknown or invalid field."""


class OutputError(SemiflexError, OSError):
    """A result file could not be written (disk full, read-only folder, quota, I/O error).

    Raised after the temporary file was removed; any previous file at the target path is
    unchanged. Being an OSError too, ``except OSError`` handlers keep working. A study records
    no run as failed for it: the run did not fail, its output could not be stored."""


class NotRigidError(SemiflexError):
    """The network has no rigid cluster spanning the periodic box (below rigidity percolation).

    The physically correct shear modulus of such a network is G = 0.
    """


class ConvergenceError(SemiflexError):
    """A solver did not converge; no modulus may be reported from its state."""


class NumericalError(SemiflexError, ArithmeticError):
    """NaN or inf appeared; the message names the stage."""


class ModelWarning(UserWarning):
    """The input is accepted and the result computed, but the model may not describe what
    the user intends (e.g. a filament longer than the box side meets its own periodic image).
    Issued with :func:`warnings.warn`; the CLI prints it as one line ``semiflex: warning: …``."""
