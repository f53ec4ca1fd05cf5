"""The one error type of the bag layer: a ValueError whose message is one line naming the cause."""

from __future__ import annotations


class BagError(ValueError):
    """Unreadable, damaged, empty or unsupported bag input (message: one line, names the value)."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))
