"""Errors a user can cause and fix: each says what is wrong and where, in one line.

`quadfail` prints a `UserError` as `quadfail <cmd>: error: <message>` and exits 2; any other
exception is a bug and keeps its traceback.
"""


class UserError(Exception):
    """Bad input from the user: a file, a value, a bag, a vehicle a controller cannot fly."""


class ConfigError(UserError, ValueError):
    """A vehicle or scenario file is wrong; the message names the file and the field."""
