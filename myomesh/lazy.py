"""A package's public names, each loaded from its module on first use (PEP 562).

A package ``__init__`` lists its API as name -> defining module::

    __all__ = lazy_package(__name__, {"solve": "myomesh.solver.solve",
                                      "Model": "myomesh.solver.model"})

``import myomesh.solver`` then loads none of those modules; ``myomesh.solver.Model`` imports
``myomesh.solver.model`` when first used and keeps the class. ``__all__`` and ``dir()`` list
the names, so ``from myomesh.solver import *`` works.

A public name may be its module's name too (``solve`` of ``myomesh.solver.solve``). Importing
such a submodule sets the package attribute to the module (the import system does so on first
load), so the package's class keeps the public object instead: it is a
:class:`LazyPackage`, the module subclass the Python reference describes for customising
module attribute access.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Mapping


class LazyPackage(types.ModuleType):
    """A package module whose public names (``_exports``: name -> module) load lazily."""

    _exports: Mapping[str, str] = types.MappingProxyType({})   # set by lazy_package

    def __getattr__(self, name: str):
        if name not in self._exports:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(self._exports[name]), name)
        self.__dict__[name] = value
        return value

    def __setattr__(self, name: str, value) -> None:
        if (name in self._exports and isinstance(value, types.ModuleType)
                and value.__name__ == f"{self.__name__}.{name}"):
            return      # the submodule named like a public name: the name keeps its object
        super().__setattr__(name, value)

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self._exports))


def lazy_package(name: str, exports: dict[str, str]) -> list[str]:
    """Make the imported package ``name`` serve ``exports`` (public name -> the module that
    defines it) lazily; return the sorted public names for ``__all__``."""
    module = sys.modules[name]
    module.__dict__["_exports"] = dict(exports)
    module.__class__ = LazyPackage
    return sorted(exports)
