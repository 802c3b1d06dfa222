"""Lazy re-exports for a package's ``__init__``: ``from model.sampling import Pipeline`` without importing every module.

A subpackage lists its public names by module; :func:`lazy_exports` gives it the module-level ``__getattr__`` and
``__dir__`` (PEP 562) that import a name's module the first time the name is asked for. Importing one module of a
package therefore imports only that module and what it needs, and a later move of a module changes one line of the
package's ``__init__``, not every import.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any


def lazy_exports(package: str, modules: Mapping[str, Sequence[str]]) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package``, whose module ``m`` provides the names ``modules[m]``."""
    where = {name: module for module, names in modules.items() for name in names}

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__() -> list[str]:
        return sorted(set(where) | set(modules))

    return __getattr__, __dir__, sorted(where)
