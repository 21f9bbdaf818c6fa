"""lapservo's errors: one base, a few families; callers catch families, never built-in types.

    LapservoError
    ├── InputError            bad input, checked before work: exit 2, one line
    │   ├── ConfigError       a configuration key or value (names file, key, allowed values)
    │   ├── PluginError       a plug-in that cannot be found, imported, built, or is of the wrong kind
    │   ├── PlanError         an infeasible reference plan
    │   ├── OrganMeshError    an organ mesh that cannot be used
    │   ├── SoftBodyError     soft-body settings the physics cannot integrate
    │   └── OutputFolderError an output folder that cannot be used (--out)
    ├── RunError              a run that failed while stepping: exit 1, status failed
    │   ├── SimulationDiverged    the physics blew up (NaN / inf state)
    │   ├── IKInfeasible          the IK found no joint command
    │   ├── PluginOutputError     a plug-in returned something unusable (names its class)
    │   │   ├── ControllerOutputError
    │   │   ├── TrackerOutputError
    │   │   └── EstimatorOutputError
    │   └── PluginFailure         a plug-in raised while it ran (its own bug, its class named)
    ├── EpisodeInitializationError    an episode's draw cannot be applied (reset retries)
    ├── ResetNeeded           step() before reset(), or after the episode ended
    └── OutputError           an output file cannot be written (disk full, read-only)

The input errors keep ``ValueError`` as a second base, :class:`OutputError` ``OSError``, and
:class:`SimulationDiverged` ``FloatingPointError``, so code written against the built-in types
goes on working. This module imports nothing: every layer may use it.
"""

from __future__ import annotations


class LapservoError(Exception):
    """The base of every error lapservo raises on purpose."""


# ----------------------------------------------------------------------------- bad input


class InputError(LapservoError, ValueError):
    """Bad input, found before any expensive work; the message names the file, key or value
    and what is allowed (the CLI prints it as one line and exits 2)."""


class ConfigError(InputError):
    """A configuration problem; the message names the file, the key and what is allowed."""


class PluginError(InputError):
    """A plug-in that cannot be found, imported or built, or is not of the kind asked for; the
    message says which and why."""


class PlanError(InputError):
    """The reference plan is infeasible; the message says which limit and by how much."""


class OrganMeshError(InputError):
    """A user mesh that cannot be used; the message names the file, the problem and what is
    allowed."""


class SoftBodyError(InputError):
    """The compiled soft body cannot be simulated with these settings (says which and why)."""


class OutputFolderError(InputError):
    """An output folder that cannot be used (not a folder, not empty, not writable)."""


# ----------------------------------------------------------------------------- run failures


class RunError(LapservoError):
    """A run that failed while stepping (the CLI exits 1 with ``status: failed``)."""


class SimulationDiverged(RunError, FloatingPointError):
    """The physics state became non-finite (the message gives the time)."""


class IKInfeasible(RunError):
    """The differential IK found no joint command for the frame's twist."""


class PluginOutputError(RunError):
    """A plug-in returned an unusable result; ``plugin`` names its class."""

    def __init__(self, message: str, plugin: str = ""):
        super().__init__(message)
        self.plugin = plugin


class ControllerOutputError(PluginOutputError):
    """A controller returned a twist that is not 6 finite numbers (or not a ControlOutput)."""


class TrackerOutputError(PluginOutputError):
    """A tracker returned wrong shapes, vertex ids, validity or confidences."""


class EstimatorOutputError(PluginOutputError):
    """A surface estimator returned wrong shapes or non-finite positions."""


class PluginFailure(RunError):
    """A plug-in raised while it ran (a bug of the plug-in, not of lapservo's loop); ``plugin``
    names its class, ``__cause__`` holds the original error."""

    def __init__(self, message: str, plugin: str = ""):
        super().__init__(message)
        self.plugin = plugin


# ----------------------------------------------------------------------------- episodes, files


class EpisodeInitializationError(LapservoError):
    """An episode's draw cannot be applied (an infeasible start pose or plan, a stiffness the
    step cannot integrate); ``reset`` draws again, up to ``run.max_reset_attempts``."""


class ResetNeeded(LapservoError, RuntimeError):
    """A loop or environment stepped before ``reset()`` or after its episode ended."""


class OutputError(LapservoError, OSError):
    """An output file cannot be written (disk full, read-only, not a folder)."""
