"""One root error, and the few kinds under it that callers handle differently.

The command line maps :class:`UsageError` (and so :class:`ConfigError`) to exit
code 2, every other :class:`NavsvcError` (a link, a log, an input that fails
while running) to 1.
"""


class NavsvcError(Exception):
    """Root of every error navsvc raises on purpose."""


class UsageError(NavsvcError):
    """The command asked for something that cannot be: a bad flag value, a file of the wrong kind."""


class ConfigError(UsageError, ValueError):
    """Bad configuration: the message names the file, field and allowed range."""


class InputError(NavsvcError):
    """A file or stream that cannot be used at all (as opposed to bad samples, which are counted)."""


class LinkError(NavsvcError):
    """A MAVLink connection that cannot be opened (port in use, no such device)."""


class ConnectionStringError(LinkError, UsageError):
    """A connection string that names no link navsvc can open (a usage error, exit 2)."""


class LogError(NavsvcError):
    """An MCAP log that cannot be written or read."""
