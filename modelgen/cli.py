"""Command-line entry point: ``modelgen <command>``.

Each command lives in its own module under ``modelgen.commands`` and is registered here.
A :class:`modelgen.errors.UserError` becomes one line on stderr and exit status 2 (an
:class:`~modelgen.errors.ExecutionError` exit status 1); a failed C build one line and
status 1. Stage and progress lines go through :mod:`logging` (``modelgen -q``/``-v`` or a
command's own ``--quiet``/``-v``: :mod:`modelgen.runtime.logs`). ``SIGTERM`` ends a
command like Ctrl-C does, through its clean-up code (a staged output folder is removed),
with status 143.
"""

from __future__ import annotations

import contextlib
import importlib
import signal
import sys
import threading

import click

from .errors import BuildError, UserError

# command name -> module in modelgen.commands exposing a click command called ``command``
_COMMANDS = {
    "cea": "cea",
    "generate": "generate",
    "docs": "docs",
    "data": "data",
    "fit": "fit",
    "run": "run",
    "simulate": "simulate",
}


# command name -> the first paragraph of its help (what ``modelgen --help`` lists), so that the
# list needs no command's module (tests check them against the commands' own help)
_SUMMARIES = {
    "cea": "Eigenvalues of the matrix model MODEL (a .toml path) in a region of the complex plane.",
    "data": "Tribometer measurement files: check, summarise, plot, synthesise.",
    "docs": "Render the derived-equations page of MODELS (names or .toml paths; default: all shipped).",
    "fit": "Fit the friction law of MODEL to each application; write OUT/parameters.csv.",
    "generate": "Re-emit generated/<model>/ (NumPy module, C source and header) for MODELS (default: all shipped).",
    "run": "Probability of stability of the brake model per friction model, as a fuzzy number.",
    "simulate": "Simulate the friction law of the law file LAW along the inputs of --inputs.",
}


class _LazyGroup(click.Group):
    """Imports a command's module only when that command is used (fast ``--help``)."""

    def list_commands(self, ctx):
        return sorted(_COMMANDS)

    def format_commands(self, ctx, formatter):
        """The command list of ``--help`` from :data:`_SUMMARIES`, formatted by click as from the
        commands themselves: importing every command's module for it (``cea``'s FE solver with
        scipy.linalg among them) made ``modelgen --help`` 0.5-0.8 s of imports."""
        stand_ins = {name: click.Command(name, help=_SUMMARIES[name]) for name in self.list_commands(ctx)}
        click.Group(commands=stand_ins).format_commands(ctx, formatter)

    def get_command(self, ctx, name):
        module_name = _COMMANDS.get(name)
        if module_name is None:
            return None
        module = importlib.import_module(f"modelgen.commands.{module_name}")
        return module.command

    def resolve_command(self, ctx, args):
        name, command, rest = super().resolve_command(ctx, args)
        if command is not None:
            _refuse_repeated_options(ctx, command, rest)
        return name, command, rest


def _refuse_repeated_options(ctx, command, args: list[str]) -> None:
    """A single-valued option given twice is a usage error: click would keep the last value
    silently (``--models a --models b`` ran ``b`` alone). Options that take several values
    (``multiple``, counts) may repeat. A group's subcommand is checked with its own options."""
    single = {}
    for param in command.params:
        if isinstance(param, click.Option) and not (param.multiple or param.count or param.is_flag):
            single.update({opt: param for opt in param.opts + param.secondary_opts})
    seen = {}
    for i, token in enumerate(args):
        if token == "--":
            return
        param = single.get(token.split("=", 1)[0] if token.startswith("--") else token)
        if param is not None:
            seen[param.name] = seen.get(param.name, 0) + 1
            if seen[param.name] == 2:
                raise click.UsageError(f"option {param.opts[-1]} is given more than once; give it once (a later "
                                       "value would silently replace the earlier one)", ctx)
        elif isinstance(command, click.Group) and not token.startswith("-"):
            sub = command.get_command(ctx, token)
            if sub is not None:
                _refuse_repeated_options(ctx, sub, args[i + 1:])
            return


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="modelgen")
@click.option("-q", "--quiet", is_flag=True, help="No progress output (warnings and errors only).")
@click.option("-v", "--verbose", count=True, help="Details of every stage (debug lines).")
def cli(quiet, verbose):
    """modelgen: brake-squeal stability under uncertain friction.

    Derives the Method-of-Augmented-Dimensioning system of a brake model and a friction
    law symbolically, generates fast evaluators, fits friction laws to measurements and
    returns the probability of stability as a fuzzy number.
    """
    from .runtime import logs

    logs.configure(-1 if quiet else (1 if verbose else 0))   # a command's own --quiet / -v apply after


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so that ``finally`` and ``with`` blocks run."""


@contextlib.contextmanager
def _sigterm_unwinds():
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv``; returns the exit status. A failure of the machine while
    writing (a full disk, a file system that turned read-only) is one line and status 1."""
    try:
        return _dispatch(argv)
    except OSError as exc:
        from .runtime.atomic import environment_failure

        line = environment_failure(exc)
        if line is None:
            raise
        click.echo(f"modelgen: {line}", err=True)
        return 1


def _dispatch(argv: list[str] | None) -> int:
    try:
        with _sigterm_unwinds():
            status = cli.main(args=argv, prog_name="modelgen", standalone_mode=False)
    except Terminated:
        click.echo("modelgen: terminated", err=True)
        return 128 + signal.SIGTERM
    except UserError as exc:
        click.echo(f"modelgen: {exc}", err=True)
        return exc.exit_code
    except BuildError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "C build failed"
        click.echo(f"modelgen: C backend unavailable: {first} (use --backend numpy or auto)", err=True)
        return 1
    except click.exceptions.Abort:
        click.echo("modelgen: aborted", err=True)
        return 130
    except getattr(click.exceptions, "NoArgsIsHelpError", ()) as exc:  # `modelgen` or `modelgen data` alone
        click.echo(exc.ctx.get_help())
        return 0
    except click.UsageError as exc:
        where = exc.ctx.command_path if exc.ctx is not None else "modelgen"
        click.echo(f"modelgen: {exc.format_message()} (see '{where} --help')", err=True)
        return 2
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Exit as exc:
        return exc.exit_code
    return status if isinstance(status, int) else 0   # click returns an Exit's status without standalone mode


def run() -> None:
    """The console entry point (``modelgen``, ``python -m modelgen``): :func:`main`, then the
    process ends with its status without the interpreter's teardown (:func:`exit_now`)."""
    exit_now(main())


def exit_now(status: int) -> None:
    """End the process with ``status`` as the interpreter would, less its teardown.

    What an exit does first still runs, in its order: the thread pools' exit hooks and the
    join of every non-daemon thread, then the ``atexit`` functions (logging, multiprocessing,
    temporary folders), then stdout and stderr are flushed. Skipped is the interpreter's
    teardown: freeing every module's objects one by one (the procedure's arrays, the
    derivations, the caches of sympy, NumPy and pyarrow), which cost a warm study 0.3-1 s
    and writes nothing. Only for a finished command line, and not under a profiler or a
    tracer; :func:`main` itself returns."""
    import atexit
    import os

    shutdown = getattr(threading, "_shutdown", None)
    # an interpreter without the hook, or a profiler or tracer (``python -m cProfile -m
    # modelgen``, a debugger) that writes its results after the command returns: the usual exit
    if shutdown is None or sys.getprofile() is not None or sys.gettrace() is not None:
        sys.exit(status)
    shutdown()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status if isinstance(status, int) and 0 <= status <= 255 else 1)


if __name__ == "__main__":
    run()
