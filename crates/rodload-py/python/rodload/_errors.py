"""The exceptions of rodload (raised by the extension module with the CLI's messages)."""


class RodloadError(RuntimeError):
    """A rodload operation failed (e.g. a solve did not succeed); the message is the CLI's."""


class InputError(RodloadError, ValueError):
    """Bad input: a wrong array shape, NaN, a missing or invalid rod key, points tip-first, a
    bad option. A ``ValueError``; the message is the one ``rodload`` (the CLI) prints."""
