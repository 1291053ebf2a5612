"""Lazy public names of a package: the submodule that defines a name is imported on its first access."""

from __future__ import annotations

import importlib


def lazy_names(package: str, sources: dict[str, str], namespace: dict):
    """The ``__getattr__`` and ``__dir__`` of a package whose public names load on first access.

    Parameters
    ----------
    package : str
        The package's name, for the ``AttributeError`` message.
    sources : dict of str to str
        Public name → the module that defines it.
    namespace : dict
        The package's ``globals()``: a name is kept there once loaded, so later accesses are plain lookups.

    Returns
    -------
    getattr, dir : callable
        Assign them to the package's ``__getattr__`` and ``__dir__``.
    """
    def __getattr__(name: str):
        source = sources.get(name)
        if source is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(source), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(sources))

    return __getattr__, __dir__
