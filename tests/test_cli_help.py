"""``modelgen --help`` lists the commands without importing their modules, with the text
click makes from each command's own help."""

import importlib
import inspect
import re
import subprocess
import sys

import click

from modelgen import cli


def test_every_listed_summary_is_the_first_paragraph_of_its_commands_help():
    assert set(cli._SUMMARIES) == set(cli._COMMANDS)
    for name, module in cli._COMMANDS.items():
        command = importlib.import_module(f"modelgen.commands.{module}").command
        assert cli._SUMMARIES[name] == inspect.cleandoc(command.help).split("\n\n")[0], name


def test_help_lists_what_the_commands_themselves_would_give():
    ctx = click.Context(cli.cli, info_name="modelgen")
    mine, theirs = ctx.make_formatter(), ctx.make_formatter()
    cli.cli.format_commands(ctx, mine)
    click.Group.format_commands(cli.cli, ctx, theirs)      # from the imported commands
    assert mine.getvalue() == theirs.getvalue()
    assert re.search(r"\n  run +Probability of stability", mine.getvalue())


def test_help_imports_no_command_module():
    code = ("import sys\nfrom modelgen.cli import main\nassert main(['--help']) == 0\n"
            "print(sorted(m for m in sys.modules if m.startswith('modelgen.commands.') or m.startswith('scipy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "Commands:" in out and out.strip().splitlines()[-1] == "[]"
