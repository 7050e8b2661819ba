"""Writes ``docs/cli.md`` from the real ``torchrl-hvac --help`` of every command at build time."""

from pathlib import Path


def write(path: Path) -> None:
    from torchrl_hvac.cli import COMMANDS, build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    lines = [
        "# Command line",
        "",
        "`torchrl-hvac COMMAND --help` prints each command's options; this page is generated "
        "from that output when the docs are built, so it cannot drift from the code.",
        "",
        "```text",
        parser.format_help().rstrip(),
        "```",
        "",
    ]
    for name in COMMANDS:
        help_text = sub.choices[name].format_help().rstrip()
        lines += [f"## `{name}`", "", "```text", help_text, "```", ""]
    text = "\n".join(lines)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
