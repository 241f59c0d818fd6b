"""Start-up of the ``semiflex`` process: numpy submodules that no command uses are run on first use.

Every mechanics command imports scipy.sparse, and scipy.sparse imports scipy's array-API layer,
which copies every public name of numpy (``scipy._lib.array_api_compat.numpy``). numpy loads some
submodules only when their name is first looked up (PEP 562); the copy looks them all up and so
runs them, among them numpy.f2py (the Fortran wrapper generator, 0.13 s here, most of it compiling
regular expressions), numpy.testing (0.04 s) and numpy.ctypeslib. No semiflex command uses them.

:func:`defer_unused_numpy_modules` puts a finder in front of ``sys.meta_path`` that gives those
modules the standard library's :class:`importlib.util.LazyLoader`: the module object is made and
bound as before, and its code runs on the first attribute access, so a program that does use them
sees the same module. Only the console entry point (:func:`semiflex.cli.console`) installs it;
importing semiflex, or calling :func:`semiflex.cli.main` from a program, changes nothing.
Measured in benchmarks/bench_startup.py (docs/results.md, start-up).

:func:`skip_collection_at_exit` (the console entry's last step, after the command has returned
or raised) moves every object the garbage collector tracks into its permanent generation
(:func:`gc.freeze`). The interpreter's teardown otherwise runs the cycle collector several times
over the ~50 000 objects that numpy, scipy and semiflex's modules made (0.15–0.25 s of
a TOML ``shear`` on this machine, more than numpy's whole import). Teardown still clears every
module and frees every object whose reference count falls to zero, ``atexit`` handlers and
``weakref.finalize`` callbacks still run; only objects kept alive by a reference cycle are left
to the operating system, whose finalisers Python does not promise to run at exit anyway
(the data model's note on ``__del__``).
"""

from __future__ import annotations

import gc
import importlib.util
import sys

#: numpy submodules that the semiflex command never uses (checked by tests/test_startup.py:
#: numpy.polynomial and numpy.ma are used, by the bending terms and by matplotlib, so they are
#: left alone: deferring them would save nothing)
DEFERRED = frozenset({"numpy.f2py", "numpy.testing", "numpy.ctypeslib"})


class _DeferredFinder:
    """The spec the other finders give for a name of :data:`DEFERRED`, with a lazy loader (a
    meta path finder: ``find_spec`` is the whole protocol; importlib.abc's base class would
    import importlib.resources and tempfile, 20 ms here, for nothing)."""

    def find_spec(self, name, path, target=None):
        if name not in DEFERRED:
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        if spec.loader is not None and hasattr(spec.loader, "exec_module"):
            spec.loader = importlib.util.LazyLoader(spec.loader)
        return spec


def skip_collection_at_exit() -> None:
    """Exempt every object tracked now from the collections of the interpreter's teardown."""
    gc.freeze()


def defer_unused_numpy_modules() -> None:
    """Install the finder (once; a module already imported stays as it is)."""
    if not any(isinstance(f, _DeferredFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _DeferredFinder())
