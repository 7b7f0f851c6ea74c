"""The one error type of gain tuning."""

from __future__ import annotations

__all__ = ["TuneError"]


class TuneError(ValueError):
    """A tuning setting that is not accepted; the message is one line naming the setting, its value and
    what is accepted."""
