"""The one exception hierarchy of safemotion.

Every error the library raises on purpose derives from :class:`SafemotionError`, so a
caller can catch one type. Messages name what was wrong and, where there is a choice,
list the valid choices.
"""

from __future__ import annotations


class SafemotionError(Exception):
    """Base class of every safemotion error."""


class NoSolutionError(SafemotionError):
    """The input is valid but the optimisation it states failed (an infeasible plan, a solver
    that did not converge): the message is the diagnosis. The command line exits 1 (invalid
    input, every other :class:`SafemotionError`, exits 2)."""


class IKError(SafemotionError):
    """Inverse kinematics found no configuration that puts a frame at a pose. A waypoint out
    of reach is invalid input: the command line exits 2, like any other
    :class:`SafemotionError` that is not a :class:`NoSolutionError`."""


class ModelError(SafemotionError):
    """A robot model cannot be built or a name (robot, frame, joint) is unknown."""


class UrdfError(ModelError):
    """A URDF robot (scenario ``robot.urdf`` or ``robot.example_robot_data``) cannot be built:
    the file does not parse, names an unsupported joint type, a missing mesh, a moving link
    without inertia, a closed chain, ... The message names the URDF element; ``field`` is the
    scenario field under ``robot`` that the problem is reported at (``urdf``, ``tcp.link``,
    ``limits.a_max``, ...)."""

    def __init__(self, message: str, field: str = "urdf"):
        self.field = field
        super().__init__(message)


class ScenarioError(SafemotionError):
    """A scenario file is invalid. ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class CurveError(SafemotionError):
    """A safety curve is ill-defined (e.g. a table that is not monotone)."""


class ArtifactError(SafemotionError):
    """A Plan or Log cannot be saved or loaded (unknown version, missing field)."""


class SingularityError(SafemotionError):
    """A quantity is undefined at this configuration (e.g. rank-deficient Jacobian)."""


class RcmError(SafemotionError):
    """Trocar (RCM) kinematics or control cannot do what was asked: a trocar out of reach,
    a pose not reachable through it, an insertion depth or wrist angle outside its range."""


def unknown_choice(kind: str, name: str, choices: list[str] | tuple[str, ...]) -> str:
    """Format the message for an unknown name, listing the valid choices."""
    return f"unknown {kind} {name!r}; valid choices: {', '.join(sorted(choices))}"


class PlannerError(NoSolutionError):
    """The offline planner failed: an infeasible problem or a solver that did not converge.

    ``groups`` lists the constraint groups that could not be met, largest violation first,
    as ``(group name, largest violation)`` pairs (from the solver's last iterate).
    """

    def __init__(self, message: str, groups: list[tuple[str, float]] | None = None):
        self.groups = list(groups or [])
        super().__init__(message)


class ExportError(SafemotionError):
    """A plan cannot be exported as asked (a rate out of range, too many samples, a plan the
    checker does not call safe without ``force``): invalid input, the command line exits 2."""
