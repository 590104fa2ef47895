"""The `aomitsuba` command: a thin layer over the library.

Each pipeline stage registers its commands from its own module. Library errors
(:class:`~aomitsuba.errors.AomitsubaError`) become one line on stderr and exit code 1.
"""

import sys

import typer

from ..errors import AomitsubaError, Note

app = typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False, add_completion=False,
                  rich_markup_mode=None,  # plain help: "A:B:S" must not become an emoji
                  help="Precomputed ambient occlusion for animated character skins.")


def _register() -> None:
    from . import bake, character, demo, export, model, motion, validate, view
    for module in (character, motion, bake, model, validate, export, view, demo):
        module.register(app)


@app.callback()
def _root() -> None:
    """Precomputed ambient occlusion for animated character skins."""


@app.command()
def version() -> None:
    """Print the versions of aomitsuba, Mitsuba and Dr.Jit."""
    import drjit
    import mitsuba

    from .. import __version__
    print(f"aomitsuba {__version__}, mitsuba {mitsuba.__version__}, drjit {drjit.__version__}")


_register()


def _show_note(message, category, filename, lineno, file=None, line=None, _default=None):
    """Notes about the user's input (:class:`~aomitsuba.errors.Note`) as one line each."""
    if issubclass(category, Note):
        print(f"aomitsuba: note: {message}", file=sys.stderr)
    else:
        _default(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    import functools
    import warnings
    warnings.showwarning = functools.partial(_show_note, _default=warnings.showwarning)
    try:
        rv = app(args=argv, standalone_mode=False)
    except AomitsubaError as e:
        print(f"aomitsuba: error: {e}", file=sys.stderr)
        return 1
    except typer.Abort:
        print("aomitsuba: aborted", file=sys.stderr)
        return 130
    except typer.TyperException as e:  # usage errors: typer formats them itself
        e.show()
        return e.exit_code
    except OSError as e:  # e.g. a missing or unreadable file passed on the command line
        print(f"aomitsuba: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 1
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
