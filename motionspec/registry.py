"""Plugin registries fed by Python entry points.

A plugin kind (constraints, costs, backends) is one entry point group. Built-ins register
through the same ``pyproject.toml`` groups a user's package would use, so there is one way
in. Loading is lazy: an entry point is imported the first time its name is asked for.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from motionspec.errors import MotionspecError


class Registry:
    """Names -> plugin objects for one entry point group (``motionspec.constraints``, ...)."""

    def __init__(self, group: str) -> None:
        self.group = group
        self._entry_points: dict[str, EntryPoint] | None = None
        self._loaded: dict[str, Any] = {}

    def _points(self) -> dict[str, EntryPoint]:
        if self._entry_points is None:
            self._entry_points = {ep.name: ep for ep in entry_points(group=self.group)}
        return self._entry_points

    def register(self, name: str, plugin: Any) -> None:
        """Add a plugin by hand (tests, notebooks); entry points are the normal way."""
        self._loaded[name] = plugin

    def names(self) -> list[str]:
        """Every registered name, sorted."""
        return sorted(set(self._points()) | set(self._loaded))

    def __contains__(self, name: str) -> bool:
        return name in self._loaded or name in self._points()

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def get(self, name: str) -> Any:
        """The plugin registered as ``name``; raises with the valid names listed."""
        if name not in self._loaded:
            point = self._points().get(name)
            if point is None:
                valid = ", ".join(self.names()) or "none"
                raise MotionspecError(f"unknown {self.group} plugin {name!r}; valid: {valid}")
            self._loaded[name] = point.load()
        return self._loaded[name]


def constraints() -> Registry:
    """The registry of equality and inequality constraint plugins."""
    return Registry("motionspec.constraints")


def costs() -> Registry:
    """The registry of cost plugins."""
    return Registry("motionspec.costs")


def backends() -> Registry:
    """The registry of evaluation backends (grid, interval, taylor)."""
    return Registry("motionspec.backends")


@dataclass(frozen=True)
class TermRegistries:
    """The registries a task's terms are resolved from, passed explicitly from
    ``load_task`` to ``compile_task``."""

    constraints: Registry
    costs: Registry

    @staticmethod
    def installed() -> TermRegistries:
        """The installed plugins (entry points)."""
        return TermRegistries(constraints(), costs())
