"""Errors that are the user's to fix: the CLI prints their message on one line and exits with status 2."""

from __future__ import annotations


def one_line(text: object, limit: int | None = None) -> str:
    """``text`` (a message, an exception) on one line: every run of whitespace one space, at most ``limit`` characters.

    A text cut at ``limit`` ends in ``...`` (``limit`` counts them).
    """
    s = " ".join(str(text).split())
    return s if limit is None or len(s) <= limit else s[: limit - 3] + "..."


class UserError(Exception):
    """Base class of every error caused by input (data, config, arguments, files); CLI exit status 2."""

    exit_code: int = 2


class DataError(UserError):
    """A data file or catalogue is missing, malformed, in the wrong units or physically implausible."""


class ConfigError(UserError):
    """A configuration file or override has an unknown key, a wrong type or an invalid value."""


class ScenarioError(UserError):
    """A scenario string is not of the allowed form."""


class RoadTooShortError(UserError):
    """An event's travel distance does not fit on the SUMO road."""


class CheckpointError(UserError):
    """A checkpoint file is corrupt, truncated, of another format or of another network size."""


class SumoError(UserError):
    """SUMO could not be started (binary or library missing) or failed during a run."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into the same clean stop as Ctrl-C (checkpoints and finished runs are kept)."""
