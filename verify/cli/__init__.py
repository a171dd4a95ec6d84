"""The ``taskvet`` command: one module per command, registered in :data:`COMMANDS`.

    taskvet validate SPEC              check a spec; exit 0, or its problems and exit 2
    taskvet run SPEC TRACE [--json]    run the supervisor over a JSON Lines trace ('-' is stdin)
    taskvet graph SPEC                 the automaton as Graphviz DOT
    taskvet check SPEC [--mutants]     prove the properties and built-in checks
    taskvet export SPEC ...            the automaton for other tools (see --help)
    taskvet fuzz SPEC --budget N       a fuzz campaign against the properties
    taskvet monitor SPEC TRACE         the runtime monitors over a recorded trace
    taskvet replay SPEC TRACE          the trace in the 2D proxy, with an animation
    taskvet experiment SPEC --model M  seeded surgeons through the closed loop with the network
    taskvet episodes SPEC              closed-loop perception data from the proxy
    taskvet risk SPEC --error-model F  the spec's risks on the perception error model
    taskvet risk fit MODEL --spec S    the error model of a network, from held-out users
    taskvet tune SPEC [--param N=L:H]  exact verdict regions of the properties over parameters
    taskvet report SPEC --out DIR      the safety report (HTML, JSON, JUnit, SARIF, PDF)
    taskvet perception ...             train, evaluate and stream the perception network
                                       (with the perception extra)

Every command takes ``--set NAME=VALUE`` (repeatable) to override a parameter. Exit codes:
0 success, 1 a finding (a property fails, a trace violates one), 2 spec, trace or usage errors
(a one-line message, never a traceback), 130 interrupted.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

import click

from automaton import TaskvetError

#: Every command: (module, command name); a new command adds one line here.
COMMANDS: tuple[tuple[str, str], ...] = (
    ("verify.cli.validate", "validate"),
    ("verify.cli.run", "run"),
    ("verify.cli.graph", "graph"),
    ("verify.cli.check", "check"),
    ("verify.cli.export", "export"),
    ("verify.cli.replay", "replay"),
    ("verify.cli.experiment", "experiment"),
    ("verify.cli.experiment", "episodes"),
    ("verify.cli.fuzz", "fuzz"),
    ("verify.cli.fuzz", "monitor"),
    ("verify.cli.risk", "risk"),
    ("verify.cli.tune", "tune"),
    ("verify.cli.report", "report"),
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="taskvet")
def main() -> None:
    """taskvet: specify, verify, fuzz and review task automata such as a surgical robot's
    supervisor."""


for _module, _name in COMMANDS:
    main.add_command(getattr(importlib.import_module(_module), _name))


def _mount_optional() -> None:
    """Commands of packages whose extras may be absent mount themselves when importable."""
    import importlib

    try:
        module = importlib.import_module("perception.commands")
    except ImportError:
        return
    group = getattr(module, "group", None)
    if isinstance(group, click.Command):
        main.add_command(group)


def _subcommand(ctx: click.Context | None) -> str:
    """The command's words after the program's name, however it was started (``taskvet``
    or ``python -m verify``, whose command path has more words than the program's name)."""
    names = []
    while ctx is not None and ctx.parent is not None:
        names.append(ctx.info_name or "")
        ctx = ctx.parent
    return " ".join(reversed(names))


def entry(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code instead of raising SystemExit."""
    _mount_optional()
    try:
        code = main.main(args=list(argv) if argv is not None else None, standalone_mode=False)
        if isinstance(code, int):  # click returns an Exit's code when not standalone
            return code
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.UsageError as exc:
        command = _subcommand(exc.ctx)
        hint = f" (see 'taskvet {command} --help')" if command else " (see 'taskvet --help')"
        click.echo(f"taskvet: error: {exc.format_message()}{hint}", err=True)
        return 2
    except click.Abort:
        click.echo("taskvet: interrupted", err=True)
        return 130
    except TaskvetError as exc:
        click.echo(str(exc), err=True)
        return 2
    except BrokenPipeError:
        return 0
    except OSError as exc:  # an output file or folder that cannot be written
        where = f" {exc.filename}" if exc.filename else ""
        click.echo(f"taskvet: error: cannot write{where}: {exc.strerror or exc}", err=True)
        return 2
    except KeyboardInterrupt:
        click.echo("taskvet: interrupted", err=True)
        return 130
    return 0


def main_entry() -> None:
    sys.exit(entry())
