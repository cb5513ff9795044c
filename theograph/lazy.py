"""Names of a package loaded from its submodules when first asked for (PEP 562), so that importing the
package does not import what a submodule needs (pyproj, rerun).

    __getattr__, __dir__ = lazy_exports(__name__, {"parse_angle": "angles", ...})
"""

from __future__ import annotations

import importlib
import sys


def lazy_exports(package: str, module_of: dict[str, str]):
    """The ``__getattr__`` and ``__dir__`` of ``package`` for the names ``module_of`` maps (name -> submodule);
    a name is imported once and then kept in the package's namespace."""

    def __getattr__(name):
        module = module_of.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(module_of))

    return __getattr__, __dir__
