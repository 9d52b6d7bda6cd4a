"""The QP controller's tasks, one class per file, and their registry.

:data:`TASKS` maps a name to a factory ``factory(controller) -> list[Task]`` (empty when the
task is off, e.g. the reflected-mass task at weight 0); the controller builds its task list
from it, in this order, when it is created. Adding a task: a :class:`Task` subclass in
``qpctrl/wbc/tasks/<name>.py`` and one entry here (or ``TASKS[name] = factory`` at run time).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from qpctrl.wbc.tasks.base import Task
from qpctrl.wbc.tasks.joint import JointTask
from qpctrl.wbc.tasks.pose import PoseTask
from qpctrl.wbc.tasks.posture import PostureTask
from qpctrl.wbc.tasks.reflected_mass import ReflectedMassTask

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController

TaskFactory = Callable[["QPTrackingController"], list[Task]]

TASKS: dict[str, TaskFactory] = {
    "pose": PoseTask.from_controller,
    "joint": JointTask.from_controller,
    "reflected_mass": ReflectedMassTask.from_controller,
    "posture": PostureTask.from_controller,
}

__all__ = ["TASKS", "JointTask", "PoseTask", "PostureTask", "ReflectedMassTask", "Task"]
