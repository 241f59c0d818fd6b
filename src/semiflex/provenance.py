"""What produced a result: the identity of the code and the linear-algebra backend.

Stored results (study runs, their catalogue keys, creep checkpoints, kinetic results) record
:func:`provenance`, and the study cache key includes :func:`code_identity` and the backend, so
a resumed study never reuses a result computed by other code or another solver.

:func:`code_identity` is the SHA-256 of the abstract syntax trees of every module under
``src/semiflex`` (``ast.dump`` without line numbers, with module, class and function
docstrings removed), computed once per process. Editing comments, docstrings, blank lines or
formatting therefore keeps stored results valid; any change to what the code does (a constant,
an expression, a default argument, a new module) gives a new identity. The AST representation
belongs to the Python version, so a new Python minor version also gives a new identity — on
the safe side: results are recomputed, never silently mixed. Libraries (numpy, scipy,
scikit-sparse) are recorded with their versions, but are not part of the key.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import platform
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


#: the statements whose bodies can hold a definition (definitions are statements, never expressions)
_BLOCKS = (ast.stmt, ast.excepthandler, ast.match_case)


def _without_docstrings(tree: ast.AST) -> ast.AST:
    """``tree`` with the docstring of its module and of every class and function removed (a body
    left empty gets ``pass``). Only statements are visited: a definition is never inside an
    expression, and the expressions are most of the nodes."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                node.body = body[1:] or [ast.Pass()]
        stack.extend(c for c in ast.iter_child_nodes(node) if isinstance(c, _BLOCKS))
    return tree


def _record(rel: str, text: str) -> bytes:
    """What one module adds to an identity: its path and the ``ast.dump`` of its docstring-free tree."""
    tree = _without_docstrings(ast.parse(text, filename=rel))
    return (rel.encode("utf-8") + b"\0"
            + ast.dump(tree, annotate_fields=True, include_attributes=False).encode("utf-8") + b"\0")


def source_identity(files: dict[str, str]) -> str:
    """SHA-256 (hex) of modules given as {relative path: source text}: each path and the
    ``ast.dump`` of its docstring-free tree, in sorted path order."""
    h = hashlib.sha256()
    for rel in sorted(files):
        h.update(_record(rel, files[rel]))
    return h.hexdigest()


def _excluded(rel: str, exclude: tuple[str, ...]) -> bool:
    return any(rel == e or rel.startswith(e.rstrip("/") + "/") for e in exclude)


def _package_files() -> dict[str, str]:
    """{path relative to the package: source text} of every module of the package."""
    return {f.relative_to(_PACKAGE).as_posix(): f.read_text(encoding="utf-8") for f in _PACKAGE.rglob("*.py")
            if "__pycache__" not in f.parts}


#: modules and packages a study run (``semiflex.study.run_task``) never imports: the command
#: line, figures and reports, file import, and the time-dependent protocols. They do not enter
#: :func:`study_code_identity`; tests/test_contracts.py runs every study task and checks that
#: none of them was imported, so this list cannot silently go stale.
STUDY_EXCLUDED = ("cli.py", "viz", "reproduction.py", "io.py",
                  "kinetics", "dynamics", "protocols/creep.py", "protocols/rheology.py")


@functools.lru_cache(maxsize=1)
def _package_identities() -> tuple[str, str]:
    """(:func:`code_identity`, :func:`study_code_identity`) from one pass over the package: each
    module is parsed once for both (a study run records both; two passes took 2 × 1.4 s)."""
    whole, study = hashlib.sha256(), hashlib.sha256()
    files = _package_files()
    for rel in sorted(files):
        record = _record(rel, files[rel])
        whole.update(record)
        if not _excluded(rel, STUDY_EXCLUDED):
            study.update(record)
    return whole.hexdigest(), study.hexdigest()


def code_identity() -> str:
    """SHA-256 (64 hex digits) of the semiflex package's code, see the module docstring; computed
    once per process."""
    return _package_identities()[0]


def study_code_identity() -> str:
    """SHA-256 of the code a study run executes: :func:`code_identity` without the modules
    of :data:`STUDY_EXCLUDED`. A change to the kinetics, the CLI or the report writer then
    keeps stored study results; a change to anything a run computes with does not."""
    return _package_identities()[1]


def code_version() -> str:
    """The code that computes a study run: ``<__version__>+<identity>``, the identity being the
    SHA-256 of the syntax trees, without docstrings, of every module a study run can execute
    (:func:`study_code_identity`: comment and docstring edits, and changes to the CLI, reports,
    kinetics or dynamics, keep stored results; any other code change does not)."""
    from semiflex import __version__

    return f"{__version__}+{study_code_identity()}"


def linear_solver(backend: str = "auto") -> dict:
    """{"backend": "cholmod" | "pardiso" | "cholespy" | "superlu", "method": what it does} for
    ``backend`` as resolved on this machine ("auto": CHOLMOD from scikit-sparse when installed,
    else PARDISO from pypardiso, else cholespy's CHOLMOD, else SuperLU)."""
    from semiflex.solve.linalg import METHODS, resolve_backend

    b = resolve_backend(backend)
    return {"backend": b, "method": METHODS[b]}


def _version(module: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(module)
    except metadata.PackageNotFoundError:
        return None


def provenance(backend: str = "auto", **extra) -> dict:
    """JSON-ready record of what produces a result here: semiflex version, code identity, the
    linear solver (:func:`linear_solver`), Python and library versions; ``extra`` (e.g. the
    equilibration method of a kinetic run) is added as given."""
    from semiflex import __version__

    out = {"semiflex_version": __version__, "code_sha256": code_identity(),
           "linear_solver": linear_solver(backend), "python": platform.python_version(),
           "numpy": _version("numpy"), "scipy": _version("scipy"),
           "scikit_sparse": _version("scikit-sparse"), "cholespy": _version("cholespy"),
           "pypardiso": _version("pypardiso"), "mkl": _version("mkl")}
    out.update(extra)
    return out
