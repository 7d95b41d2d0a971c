"""``acs-jax``: the command line. Each subcommand lives in its own module of this package.

A subcommand module defines ``register(subparsers)`` that adds its parser and sets
``func`` (called with the parsed namespace, returning an exit code). Modules listed in
``COMMANDS`` are imported lazily only when their command runs, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import contextlib
import errno as _errno
import importlib
import os
import signal
import sys

from acs_jax import __version__
from acs_jax.recording import RecordingError

# subcommand name -> module (in acs_jax.cli) and one-line summary
COMMANDS: dict[str, tuple[str, str]] = {
    "estimate": ("estimate", "run the attitude filter over a recording and write the attitude"),
    "evaluate": ("evaluate", "RMSE against each recording's reference orientation (BROAD metric)"),
    "tune": ("tune", "fit filter parameters by gradient descent on recordings (losses, CV, checkpoints)"),
    "report": ("report", "figures (attitude, error, peers) and an index.md summary for recordings"),
    "simulate": ("simulate", "simulate a rig, a paper experiment or the hexapod: recordings with ground truth"),
    "reproduce-paper": ("reproduce_paper", "the paper's experiments in simulation, side by side with its figures"),
    "calibrate": ("calibrate", "fit accelerometer/gyro/magnetometer/temperature calibrations, or apply one"),
    "sweep": ("sweep", "grid search over filter parameters: BROAD metric for every parameter set × recording"),
    "demo": ("demo", "the whole story on simulated data: simulate, calibrate, tune, evaluate, export, report"),
    "export-firmware": ("export_firmware", "export the frozen filter as C99 firmware (acs_params.h + acs_filter.c)"),
    "firmware-run": ("firmware_run", "build the exported C filter for this machine and run it over a recording"),
}


class CLIError(Exception):
    """An error whose message is shown to the user as it is (one line, exit code 2)."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="acs-jax",
        description="Attitude (roll, pitch, yaw) from low-cost MEMS IMUs with a differentiable JAX filter: "
        "estimate, evaluate, simulate, calibrate, tune, export firmware.",
    )
    parser.add_argument("--version", action="version", version=f"acs-jax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (mod, summary) in COMMANDS.items():
        if name != only:
            sub.add_parser(name, help=summary, add_help=False)
            continue
        try:
            module = importlib.import_module(f"acs_jax.cli.{mod}")
        except ModuleNotFoundError as e:
            if e.name == f"acs_jax.cli.{mod}":
                continue  # command not available in this build
            raise
        module.register(sub)
    return parser


def describe_os_error(e: OSError) -> str:
    """One line for an OS error: the path(s), the errno's meaning and its name
    (``out/x.csv: No space left on device [ENOSPC]``)."""
    name = _errno.errorcode.get(e.errno, "") if e.errno is not None else ""
    what = e.strerror or (e.args[0] if e.args else type(e).__name__)
    if e.errno is not None and not e.strerror:
        import os

        what = os.strerror(e.errno)
    where = ""
    if e.filename is not None:
        where = f"{e.filename}: "
        if getattr(e, "filename2", None) is not None:
            where = f"{e.filename} -> {e.filename2}: "
    return f"{where}{what}" + (f" [{name}]" if name else "")


def _early_sigint() -> None:
    """Ctrl-C while the command's modules are imported (NumPy, JAX): exit 130 quietly (nothing
    has been written yet); :func:`_sigint_flag` takes over once the command runs."""

    def handler(signum, frame):
        sys.stderr.write("acs-jax: interrupted\n")
        sys.stderr.flush()
        os._exit(130)

    try:
        signal.signal(signal.SIGINT, handler)
    except ValueError:
        pass


def _refuse_outputs_over_inputs(args) -> None:
    """Every command: ``--out``/``--json`` must not be (a hard link of) a file it reads (D1;
    :func:`acs_jax.cli.common.refuse_output_over_input`)."""
    outs = [(f"--{o}", getattr(args, o, None)) for o in ("out", "json")]
    outs = [(o, v) for o, v in outs if isinstance(v, (str, os.PathLike))]
    if not outs:
        return
    from acs_jax.cli.common import input_files, refuse_output_over_input

    ins = input_files(args)
    for opt, v in outs:
        refuse_output_over_input(v, ins, opt)


@contextlib.contextmanager
def _sigint_flag(after=None):
    """While running a command: Ctrl-C records the interrupt (:func:`acs_jax.atomic.note_interrupt`)
    before raising KeyboardInterrupt, so one swallowed by a garbage-collector callback still
    stops the run at the next safe point (no output is written after it). On leaving, the
    SIGINT handler becomes ``after`` (None: the one found on entry)."""
    from acs_jax.atomic import clear_interrupt, note_interrupt

    def handler(signum, frame):
        note_interrupt()
        raise KeyboardInterrupt

    old_hook = sys.unraisablehook

    def hook(u):  # the swallowed KeyboardInterrupt is handled through the flag: no "Exception ignored" noise
        if isinstance(u.exc_value, KeyboardInterrupt):
            return
        old_hook(u)

    try:
        old = signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    clear_interrupt()
    sys.unraisablehook = hook
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old if after is None else after)
        sys.unraisablehook = old_hook
        clear_interrupt()  # the flag belongs to this run: library callers after it write again


def main(argv: list[str] | None = None) -> int:
    as_process = argv is None  # the console entry point (tests pass argv and keep their process)
    argv = sys.argv[1:] if argv is None else argv
    if as_process:
        _early_sigint()
    # Parse only the chosen subcommand's module (fast --help of one command).
    only = next((a for a in argv if not a.startswith("-")), None)
    if only not in COMMANDS:
        only = None
    parser = build_parser(only)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if not argv else 2
    from acs_jax.atomic import interrupted

    try:
        # As a process, once the command is over (its outputs written, or an error or an
        # interrupt being reported) a Ctrl-C is ignored: Python's shutdown, which takes a
        # while after JAX, resets a handler of its own to the default one, and the process
        # would then die of SIGINT (exit -2) after a run that had completed. SIG_IGN is kept
        # through the shutdown.
        with _sigint_flag(signal.SIG_IGN if as_process else None):
            try:
                _refuse_outputs_over_inputs(args)
                rc = int(args.func(args) or 0)
            except Exception:
                if interrupted():  # e.g. a compiler child killed by the same Ctrl-C: an interrupt, not an error
                    raise KeyboardInterrupt from None
                raise
            if interrupted():  # a Ctrl-C swallowed on the way: the run does not count
                raise KeyboardInterrupt
            return rc
    except KeyboardInterrupt:
        print(f"acs-jax {args.command}: interrupted", file=sys.stderr)
        if as_process:
            # leave at once: tearing the interpreter down while XLA compiles on its threads can
            # crash (SIGSEGV); atomic writes have already removed their temporary files
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(130)
        return 130
    except (CLIError, RecordingError) as e:
        print(f"acs-jax {args.command}: error: {e}", file=sys.stderr)
        if getattr(e, "hint", None):
            print(e.hint, file=sys.stderr)
        return 2
    except OSError as e:  # EROFS, ENOSPC, ENAMETOOLONG, EISDIR, EACCES, ENOENT …: one line, no traceback
        print(f"acs-jax {args.command}: error: {describe_os_error(e)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
