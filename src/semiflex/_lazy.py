"""Lazy public names for a package (PEP 562): one helper for ``semiflex`` and ``semiflex.energy``."""

from __future__ import annotations

import importlib


def lazy_names(package: str, table: dict, namespace: dict):
    """(__getattr__, __dir__) for ``package``: a name of ``table`` (name -> defining module) is
    imported on first access and stored in ``namespace`` (the package's globals), so later
    look-ups do not come back here."""

    def __getattr__(name: str):
        mod = table.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(mod), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__
