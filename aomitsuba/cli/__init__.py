"""The `aomitsuba` command: a thin layer over the library.

Each pipeline stage registers its commands from its own module. Library errors
(:class:`~aomitsuba.errors.AomitsubaError`) become one line on stderr and exit code 1; every
other failure is one line too (see :func:`main`).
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


class _Interrupted(BaseException):
    """Ctrl-C, raised by :func:`main`'s SIGINT handler instead of KeyboardInterrupt (which click
    turns into an empty line and an Abort): one line, exit 130."""


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Every warning as one line: notes about the user's input (:class:`~aomitsuba.errors.Note`)
    as ``aomitsuba: note:``, anything else (Python's, numpy's) as ``aomitsuba: warning:``,
    without the source file and line of the library that warned."""
    if issubclass(category, Note):
        print(f"aomitsuba: note: {_one_line(message)}", file=sys.stderr)
    else:
        print(f"aomitsuba: warning: {category.__name__}: {_one_line(message)}", file=sys.stderr)


def _internal_error(e: BaseException) -> int:
    """One line for an unexpected exception (exit 2); the traceback with ``AOMITSUBA_DEBUG=1``,
    else in a log file the line names."""
    import os
    import tempfile
    import traceback
    text = "".join(traceback.format_exception(type(e), e, e.__traceback__))
    if os.environ.get("AOMITSUBA_DEBUG", "") not in ("", "0"):
        sys.stderr.write(text)
        print(f"aomitsuba: internal error: {type(e).__name__}: {_one_line(e)}", file=sys.stderr)
        return 2
    where = ""
    try:
        fd, log = tempfile.mkstemp(prefix="aomitsuba-error-", suffix=".log")
        with os.fdopen(fd, "w") as f:
            f.write(f"aomitsuba {' '.join(sys.argv[1:])}\n{text}")
        where = f" (traceback in {log}; AOMITSUBA_DEBUG=1 prints it)"
    except OSError:
        where = " (AOMITSUBA_DEBUG=1 prints the traceback)"
    print(f"aomitsuba: internal error: {type(e).__name__}: {_one_line(e)}{where}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 success; 1 bad input or environment (one ``aomitsuba: error:`` line naming the file);
    2 an unexpected exception (one ``aomitsuba: internal error:`` line, see
    :func:`_internal_error`) or a usage error (typer's message); 130 Ctrl-C (one line).
    Warnings are one line each while it runs."""
    import signal
    import warnings

    def interrupt(signum, frame):
        raise _Interrupted()
    old_show = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        old_sigint = signal.signal(signal.SIGINT, interrupt)
    except ValueError:  # not the main thread: Ctrl-C stays Python's
        old_sigint = None
    try:
        rv = app(args=argv, standalone_mode=False)
    except AomitsubaError as e:
        print(f"aomitsuba: error: {_one_line(e)}", file=sys.stderr)
        return 1
    except (_Interrupted, KeyboardInterrupt, typer.Abort):
        print("aomitsuba: interrupted", file=sys.stderr)
        return 130
    except typer.TyperException as e:  # usage errors: typer formats them itself
        e.show()
        return e.exit_code
    except OSError as e:  # e.g. a missing or unreadable file passed on the command line
        where = f"{e.filename}: " if e.filename else ""
        print(f"aomitsuba: error: {where}{_one_line(e.strerror or e)}", file=sys.stderr)
        return 1
    except RecursionError:  # a reader that does not name its file met a deeply nested input
        print("aomitsuba: error: an input file is nested too deeply to read (RecursionError)", file=sys.stderr)
        return 1
    except MemoryError:
        print("aomitsuba: error: out of memory (an input declares more data than this machine holds?)",
              file=sys.stderr)
        return 1
    except Exception as e:
        return _internal_error(e)
    finally:
        warnings.showwarning = old_show
        if old_sigint is not None:
            signal.signal(signal.SIGINT, old_sigint)
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
