"""A package's public names imported on first use (PEP 562), not with the package.

``import relax.units`` runs ``relax/__init__.py`` first; were that to import the whole pipeline,
every ``axbycz`` command (``--help`` included) would pay for it and for scipy (about 1.5 s of
start-up measured). A package's ``__init__`` instead names where each of its exports lives::

    __getattr__, __dir__ = lazy_exports(__name__, {"Chain": "relax.chain.model", ...})

and ``relax.chain.Chain`` imports :mod:`relax.chain.model` when it is first read. The targets are
absolute module names, so the import graph of ``tests/test_architecture.py`` still sees them.

A name shared by an export and the submodule defining it (``relax.calibrate``, the function in
:mod:`relax.calibrate`) stays the export after the submodule is imported, as it did when the
package imported its names eagerly (the import system binds a submodule on its package).
"""

from __future__ import annotations

import importlib
import types

__all__ = ["lazy_exports"]


def lazy_exports(package, exports):
    """Module ``__getattr__`` and ``__dir__`` functions for ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict of str to str
        Public name -> absolute name of the module that defines it.

    Returns
    -------
    getattr_, dir_ : callable
        To be bound as the package's ``__getattr__`` and ``__dir__``; a name read once is cached
        in the package's namespace.
    """
    module = importlib.import_module(package)
    namespace = module.__dict__
    shadowed = {name for name, where in exports.items() if where == f"{package}.{name}"}
    if shadowed:

        class _Package(types.ModuleType):
            def __setattr__(self, name, value):
                if name in shadowed and isinstance(value, types.ModuleType):
                    value = getattr(value, name)
                super().__setattr__(name, value)

        module.__class__ = _Package

    def getattr_(name):
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def dir_():
        return sorted(set(namespace) | set(exports))

    return getattr_, dir_
