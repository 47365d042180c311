"""The README's command synopsis and the CLI's options cannot drift apart: every option a command
has is in its synopsis lines, and every option the synopsis names exists."""

import re
from pathlib import Path

import typer.main

from demo2robot.cli import app

README = Path(__file__).resolve().parents[1] / "README.md"


def _synopsis() -> dict[str, set[str]]:
    block = README.read_text().split("## Commands", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    out: dict[str, set[str]] = {}
    current = None
    for line in block.splitlines():
        m = re.match(r"demo2robot ((?:dataset |arms )?[\w-]+)", line)
        if m:
            current = m.group(1)
            out.setdefault(current, set())
        if current:
            out[current] |= set(re.findall(r"(--[\w-]+)", line))
    return out


def _options(command) -> set[str]:
    return {o for p in command.params for o in [*p.opts, *p.secondary_opts] if o.startswith("--")} - {"--help"}


def test_the_readme_synopsis_lists_exactly_each_commands_options():
    root = typer.main.get_command(app)
    synopsis = _synopsis()
    listed = {" ".join(p) for p in [(n,) for n in root.commands]} | {
        f"{g} {n}" for g, grp in root.commands.items() if hasattr(grp, "commands") for n in grp.commands}
    for name in listed:
        command = root
        for part in name.split():
            command = command.commands[part]
        if hasattr(command, "commands"):
            continue  # a group (dataset, arms): its commands are listed on their own
        assert name in synopsis, f"README's command synopsis has no line for `demo2robot {name}`"
        have, named = _options(command), synopsis[name]
        assert not named - have, f"{name}: the README names options the CLI lacks: {sorted(named - have)}"
        assert not have - named, f"{name}: options missing from the README synopsis: {sorted(have - named)}"
