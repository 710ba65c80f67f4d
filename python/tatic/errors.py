"""User-facing errors: the CLI prints these as one line and exits non-zero."""


class TaticError(Exception):
    """A mistake in input or configuration that the user can fix; never a bug."""
