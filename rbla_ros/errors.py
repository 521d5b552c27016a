"""The package's error hierarchy: every failure the core reports is one of these."""

from __future__ import annotations


class RblaError(Exception):
    """Base class of every error that rbla_ros raises on purpose."""


class ConfigError(RblaError, ValueError):
    """A parameter or a set of parameters is invalid.

    The message always starts with the name of the offending parameter, so that a node can
    refuse to start with a line that tells the user what to fix.
    """

    def __init__(self, name: str, problem: str) -> None:
        self.name = name
        self.problem = problem
        super().__init__(f'{name}: {problem}')


class ProfileError(ConfigError):
    """The scripted operator profile is malformed."""
