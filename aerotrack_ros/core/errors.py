"""Typed bad-input errors: each carries its ``cause``, the counter key that node and replay report.

All are ``ValueError`` subclasses, so callers that only care that an input was bad keep working; the
frame path reads ``exc.cause`` instead of classifying message texts.
"""

from __future__ import annotations


class InputError(ValueError):
    """A bad input (frame, message, query): skipped and counted under ``cause``, never fatal."""

    cause = "bad_input"

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class DeserializeError(InputError):
    cause = "deserialize"


class UnsupportedEncoding(InputError):
    cause = "unsupported_encoding"


class CorruptImage(InputError):
    cause = "corrupt_compressed"


class EmptyData(InputError):
    cause = "empty_data"


class SizeMismatch(InputError):
    cause = "size_mismatch"


class InvalidSize(InputError):
    cause = "invalid_size"


class ImageTooLarge(InputError):
    cause = "too_large"


class SizeChanged(InputError):
    cause = "size_changed"


class DuplicateStamp(InputError):
    cause = "duplicate_stamp"


class StampOutOfOrder(InputError):
    cause = "out_of_order"


class BadStamp(InputError):
    cause = "bad_stamp"


class BadQuery(InputError):
    cause = "bad_query"


def cause_of(exc: BaseException) -> str:
    """The counter key of an error: its ``cause`` for an :class:`InputError`, else ``bad_input``."""
    return getattr(exc, "cause", InputError.cause)
