"""Public names of a package imported on first use (PEP 562), so that ``import ctubes`` and the ``ctubes`` command
start without JAX, scipy or the writers' libraries.

>>> ns = {"__name__": "demo"}
>>> getattr_, dir_ = lazy_attributes(ns, {"sqrt": "math", "json": "json"})
>>> getattr_("sqrt")(9.0), getattr_("json").__name__, "sqrt" in dir_()
(3.0, 'json', True)
"""

from __future__ import annotations

import importlib

__all__ = ["lazy_attributes"]


def lazy_attributes(namespace: dict, table: dict[str, str]):
    """The module-level ``__getattr__`` and ``__dir__`` of a package whose names live in other modules.

    Parameters
    ----------
    namespace : dict
        The package's ``globals()``; a name, once imported, is stored there so later look-ups are plain.
    table : dict
        Public name -> the module that defines it; a name that is the module's own last component (``gallery`` ->
        ``ctubes.design.gallery``) is the module itself.
    """

    def __getattr__(name: str):
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {namespace['__name__']!r} has no attribute {name!r}")
        loaded = importlib.import_module(module)
        value = loaded if module.rsplit(".", 1)[-1] == name and not hasattr(loaded, name) else getattr(loaded, name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__
