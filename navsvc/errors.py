"""One root error, and the few kinds under it that callers handle differently."""


class NavsvcError(Exception):
    """Root of every error navsvc raises on purpose."""


class ConfigError(NavsvcError, ValueError):
    """Bad configuration: the message names the file, field and allowed range."""


class InputError(NavsvcError):
    """A file or stream that cannot be used at all (as opposed to bad samples, which are counted)."""


class LinkError(NavsvcError):
    """A MAVLink connection that cannot be opened (port in use, no such device)."""


class LogError(NavsvcError):
    """An MCAP log that cannot be written or read."""
