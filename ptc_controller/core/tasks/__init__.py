"""The controller's tasks (pose, joint limits, posture), each handing its level as a tasks.base.Level."""
from ptc_controller.core.tasks.base import Level, LevelReport, Task  # noqa: F401
