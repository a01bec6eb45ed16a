"""The exceptions dipmpc raises, all under :class:`DipmpcError`.

Each message names the problem and the fix, so that it can be read without the traceback.
"""


class DipmpcError(Exception):
    """Base class of every error dipmpc raises on purpose."""


class UnknownRobotError(DipmpcError, KeyError):
    """A robot name that no configuration in ``robots/`` carries."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class RobotDescriptionError(DipmpcError, ValueError):
    """A URDF or robot configuration that cannot be turned into a humanoid."""


class ConfigurationError(DipmpcError, ValueError):
    """A robot configuration file (TOML) with a missing, unknown or ill-typed entry."""
