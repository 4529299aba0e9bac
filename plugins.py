"""Registries of named plants, controllers and experiments, open to plugins.

A :class:`Registry` resolves a name to an object from three sources, in this order:

1. plantlab's own entries (``name -> "module:attribute"``, imported on first use);
2. installed plugins: the entry points of the registry's group (``plantlab.plants``,
   ``plantlab.controllers``, ``plantlab.experiments``), declared in a plugin package's
   ``pyproject.toml`` as ``[project.entry-points."plantlab.controllers"] name =
   "package.module:Class"``;
3. a ``"package.module:attribute"`` spec given in place of a name (anything importable).

A plugin's name that plantlab already uses is ignored with a warning; a plugin that cannot
be imported is reported as bad input (:class:`plantlab.errors.PlantlabError`), naming it.
"""

from __future__ import annotations

import importlib
import warnings
from importlib import metadata
from typing import Any

from plantlab.errors import PlantlabError


def load_spec(spec: str, error: type[PlantlabError] = PlantlabError) -> Any:
    """Import ``"package.module:attribute"`` (dots after the colon walk attributes).

    Raises
    ------
    PlantlabError
        (or ``error``) if the spec is malformed, the module cannot be imported or it
        lacks the attribute.
    """
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name or not attribute:
        raise error(f"{spec!r} is not a 'package.module:attribute' spec")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise error(f"cannot import {module_name!r} for {spec!r}: {exc}") from exc
    for part in attribute.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise error(f"module {module_name!r} has no attribute {attribute!r}") from None
    return obj


class Registry:
    """Named objects of one kind: plantlab's own, plugins' entry points and specs.

    Parameters
    ----------
    kind : str
        What is registered (``"plant"``, ``"controller"``, ``"experiment"``), for messages.
    group : str
        Entry-point group of plugins (``"plantlab.plants"``, ...).
    builtins : dict
        ``name -> "module:attribute"`` of plantlab's own entries.
    error : type
        The :class:`PlantlabError` subclass raised for unknown names and broken plugins.
    """

    def __init__(self, kind: str, group: str, builtins: dict[str, str],
                 error: type[PlantlabError] = PlantlabError) -> None:
        self.kind, self.group, self.error = kind, group, error
        self._builtins = dict(builtins)

    def _plugins(self) -> dict[str, metadata.EntryPoint]:
        found = {}
        for entry in metadata.entry_points(group=self.group):
            if entry.name in self._builtins:
                warnings.warn(f"plugin {entry.value!r} registers the {self.kind} name "
                              f"{entry.name!r}, which plantlab already uses; ignored",
                              stacklevel=3)
                continue
            found[entry.name] = entry
        return found

    def names(self) -> list[str]:
        """plantlab's names, then the plugins' (sorted)."""
        return [*self._builtins, *sorted(self._plugins())]

    def resolve(self, name: str) -> Any:
        """The object registered as ``name``, or what a ``module:attribute`` spec names.

        Raises
        ------
        PlantlabError
            (the registry's ``error``) for an unknown name or a plugin that fails to import.
        """
        if name in self._builtins:
            return load_spec(self._builtins[name], self.error)
        plugins = self._plugins()
        if name in plugins:
            entry = plugins[name]
            try:
                return entry.load()
            except Exception as exc:  # a broken plugin: name it, keep its traceback
                raise self.error(f"{self.kind} plugin {name!r} ({entry.value}) failed to "
                                 f"load: {exc}") from exc
        if ":" in name:
            return load_spec(name, self.error)
        raise self.error(f"unknown {self.kind} {name!r}; known: {', '.join(self.names())} "
                         "(or give package.module:Name)")
