"""The whole-body tasks the episode can play (:class:`hoapcom.sim.task.Task`), by name.

A task is found by its ``name`` (``task.kind``), without a list to edit:

- every module of this package is looked into: a :class:`~hoapcom.sim.task.Task` subclass
  defined there with a ``name`` is a kind (the punch, :mod:`hoapcom.sim.tasks.punch`);
- another package offers its tasks under the entry-point group ``hoapcom.tasks``
  (``name = "module:Class"``);
- ``task.kind = "module:Class"`` names a task class by its import path (a task of your own,
  importable in every worker process).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from functools import cache
from importlib.metadata import entry_points
from typing import TypeGuard

from hoapcom.sim.config import TaskConfig
from hoapcom.sim.errors import SimConfigError
from hoapcom.sim.task import Task
from hoapcom.sim.tasks.punch import PunchOutcome, PunchTask

__all__ = [
    "ENTRY_POINT_GROUP",
    "PunchOutcome",
    "PunchTask",
    "UnknownTaskError",
    "make_task",
    "task_class",
    "task_kinds",
]

#: the entry-point group other packages register their tasks under
ENTRY_POINT_GROUP = "hoapcom.tasks"


class UnknownTaskError(SimConfigError):
    """``task.kind`` names no task: the message lists the known ones."""


@cache
def task_kinds() -> dict[str, type[Task]]:
    """Every task found, by name: this package's modules, then the entry points."""
    found: dict[str, type[Task]] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if _is_kind(cls) and cls.__module__ == module.__name__:
                found.setdefault(cls.name, cls)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        cls = ep.load()
        if _is_kind(cls):
            found.setdefault(ep.name, cls)
    return found


def _is_kind(cls: object) -> TypeGuard[type[Task]]:
    return (
        inspect.isclass(cls)
        and issubclass(cls, Task)
        and not inspect.isabstract(cls)
        and isinstance(getattr(cls, "name", None), str)
    )


def task_class(kind: str) -> type[Task]:
    """The task class of ``kind``: a known name, or ``"module:Class"``; UnknownTaskError
    (with the known names) if there is none."""
    kinds = task_kinds()
    if kind in kinds:
        return kinds[kind]
    if ":" in kind:
        module_name, _, attr = kind.partition(":")
        try:
            cls = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise UnknownTaskError(
                f"task.kind = {kind!r}: cannot import it ({exc}); give an importable "
                f"'module:Class' or one of {sorted(kinds)}",
                field="kind",
                value=kind,
            ) from None
        if not _is_kind(cls):
            raise UnknownTaskError(
                f"task.kind = {kind!r} is not a hoapcom.sim.task.Task subclass with a name",
                field="kind",
                value=kind,
            )
        return cls
    raise UnknownTaskError(
        f"task.kind = {kind!r}: no such task; known: {', '.join(sorted(kinds))} (or a task of "
        "your own as 'module:Class')",
        field="kind",
        value=kind,
    )


def make_task(config: TaskConfig) -> Task:
    """A new task of ``config.kind`` with these settings (one per env)."""
    return task_class(config.kind)(config)
