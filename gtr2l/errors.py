"""The one exception type for bad user input: `main.py` prints its message on one line and exits 2."""


class UserError(Exception):
    """Bad input the user can fix (unknown scenario, corrupt file, missing device...); the message says how."""
