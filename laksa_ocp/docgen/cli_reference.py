"""The command-line reference, generated from :func:`laksa_ocp.cli.build_parser`."""

from __future__ import annotations

import argparse

from ..cli import build_parser


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _help_of(parser: argparse.ArgumentParser, name: str) -> str:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                if choice.dest == name:
                    return choice.help or ""
    return ""


def _cell(text: str) -> str:
    """Text for a Markdown table cell (pipes, newlines and angle brackets escaped)."""
    return text.replace("|", "\\|").replace("\n", " ").replace("<", "&lt;").replace(">", "&gt;")


def _argument_rows(parser: argparse.ArgumentParser) -> list[str]:
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if action.option_strings:
            names = ", ".join(f"`{o}`" for o in action.option_strings)
            if action.nargs != 0:
                names += f" `{action.metavar or action.dest.upper()}`"
        else:
            names = f"`{action.metavar or action.dest}`"
        choices = ", ".join(f"`{c}`" for c in action.choices) if action.choices else ""
        default = ""
        if action.option_strings and action.default not in (None, False, [], argparse.SUPPRESS):
            default = f"`{action.default}`"
        if isinstance(action, argparse._AppendAction):
            default = "repeatable"
        help_text = (action.help or "") % {"default": action.default} if action.help else ""
        rows.append(f"| {names} | {_cell(choices)} | {_cell(default)} | {_cell(help_text)} |")
    return rows


def cli_reference(parser: argparse.ArgumentParser | None = None) -> str:
    """Markdown page: one section per subcommand with its usage and arguments."""
    parser = parser or build_parser()
    lines = [
        "# Command-line reference",
        "",
        "Generated from the argument parser (`laksa_ocp.cli.build_parser`).",
        "",
        f"{parser.description}",
        "",
    ]
    for name, sub in _subcommands(parser).items():
        lines += [f"## `{parser.prog} {name}`", "", _cell(_help_of(parser, name)), ""]
        usage = " ".join(sub.format_usage().replace("usage: ", "").split())
        lines += ["```text", usage, "```", ""]
        rows = _argument_rows(sub)
        if rows:
            lines += ["| argument | choices | default | meaning |", "|---|---|---|---|", *rows, ""]
    return "\n".join(lines)
