"""User-facing errors.

A :class:`QuadlandError` carries one line that says what is wrong and what to
do. The CLI prints it and exits non-zero instead of showing a traceback.
"""

from __future__ import annotations


class QuadlandError(Exception):
    """An error caused by the user's input (a file, a flag, a configuration)."""


class ConfigError(QuadlandError):
    """A configuration or scenario file is missing, malformed or inconsistent."""


class InputDataError(QuadlandError):
    """Input data (an image, a CSV, a recording) cannot be used as given."""
