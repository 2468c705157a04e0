"""The whole-body tasks the episode can play (:class:`hoapcom.sim.task.Task`), by name.

A task is found by its name (``task.kind``), without a list to edit:

- each module of this package is one task, named as the module (the punch:
  :mod:`hoapcom.sim.tasks.punch`); it defines a :class:`~hoapcom.sim.task.Task` subclass whose
  ``name`` is the module's;
- another package offers its tasks under the entry-point group ``hoapcom.tasks``
  (``name = "module:Class"``);
- ``task.kind = "module:Class"`` names a task class by its import path (a task of your own,
  importable in every worker process).

The names are known without importing any task (:func:`task_names`), so checking a
configuration loads no simulator; :func:`task_class` imports the one asked for.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, TypeGuard

from hoapcom.sim.errors import SimConfigError

if TYPE_CHECKING:
    from hoapcom.sim.config import TaskConfig
    from hoapcom.sim.task import Task

__all__ = [
    "ENTRY_POINT_GROUP",
    "UnknownTaskError",
    "check_kind",
    "make_task",
    "task_class",
    "task_names",
]

#: the entry-point group other packages register their tasks under
ENTRY_POINT_GROUP = "hoapcom.tasks"


class UnknownTaskError(SimConfigError):
    """``task.kind`` names no task: the message lists the known ones."""


def _modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def _entry_points() -> dict[str, object]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def task_names() -> list[str]:
    """The known task names: this package's modules, then the entry points' (none imported)."""
    names = _modules()
    return names + sorted(n for n in _entry_points() if n not in names)


def _unknown(kind: str) -> UnknownTaskError:
    return UnknownTaskError(
        f"task.kind = {kind!r}: no such task; known: {', '.join(task_names())} (or a task of "
        "your own as 'module:Class')",
        field="kind",
        value=kind,
    )


def check_kind(kind: str) -> None:
    """UnknownTaskError unless ``kind`` is a known name or an importable task class (a known
    name is not imported)."""
    if kind in task_names():
        return
    if ":" not in kind:
        raise _unknown(kind)
    task_class(kind)


def _is_task(cls: object) -> TypeGuard[type[Task]]:
    from hoapcom.sim.task import Task

    return (
        inspect.isclass(cls)
        and issubclass(cls, Task)
        and not inspect.isabstract(cls)
        and isinstance(getattr(cls, "name", None), str)
    )


def task_class(kind: str) -> type[Task]:
    """The task class of ``kind``: a known name, or ``"module:Class"``; UnknownTaskError
    (with the known names) if there is none."""
    if kind in _modules():
        module = importlib.import_module(f"{__name__}.{kind}")
        for _, cls in inspect.getmembers(module, _is_task):
            if cls.name == kind and cls.__module__ == module.__name__:
                return cls
        raise UnknownTaskError(  # pragma: no cover - a broken task module
            f"{module.__name__} defines no Task subclass named {kind!r}", field="kind", value=kind
        )
    points = _entry_points()
    if kind in points:
        cls = points[kind].load()  # type: ignore[attr-defined]
    elif ":" in kind:
        module_name, _, attr = kind.partition(":")
        try:
            cls = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise UnknownTaskError(
                f"task.kind = {kind!r}: cannot import it ({exc}); give an importable "
                f"'module:Class' or one of {task_names()}",
                field="kind",
                value=kind,
            ) from None
    else:
        raise _unknown(kind)
    if not _is_task(cls):
        raise UnknownTaskError(
            f"task.kind = {kind!r} is not a hoapcom.sim.task.Task subclass with a name",
            field="kind",
            value=kind,
        )
    return cls


def make_task(config: TaskConfig) -> Task:
    """A new task of ``config.kind`` with these settings (one per env)."""
    return task_class(config.kind)(config)
