"""The root of the errors hal raises on purpose (a module of its own: `hal.robot` and
`hal.profiles` both need it, and neither may import the other at load)."""


class HalError(Exception):
    """Base of the errors hal raises on purpose."""
