"""Public names of a package imported on first use (module ``__getattr__``, PEP 562).

``import analysis`` and ``import teleop`` stay cheap: each package lists where its public names
are defined, and a name's module is imported only when the name is first looked up.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, where: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of a package with lazily imported names.

    Parameters
    ----------
    package
        The package's ``__name__`` (its module must already be in ``sys.modules``).
    where
        Public name -> dotted name of the module that defines it.

    Returns
    -------
    (__getattr__, __dir__)
        To assign at the package's top level. A name found is cached in the package's namespace,
        so the lookup runs once; an unknown name raises ``AttributeError``.
    """
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
