"""User-facing errors: the CLI prints these as one line and exits non-zero."""

from __future__ import annotations

from collections.abc import Callable


class TaticError(Exception):
    """A mistake in input or configuration that the user can fix; never a bug."""


def run_main(main: Callable[[], int]) -> None:
    """A module entry (tatic.training.half, run as a module): run `main`, and turn a
    TaticError into one line on stderr and exit status 2, as the `tatic` CLI does."""
    import sys

    try:
        code = main()
    except TaticError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    raise SystemExit(code)
