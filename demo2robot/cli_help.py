"""`--help` that names values the way the options' metavars do (FILE, DIR, N, X,Y, NAME=ADDRESS)
instead of typer's Python types: typer 0.29 shows `<bool>` beside every flag (even `--help`), an
argument's type (`<path>`) beside its name and `{source}` in the usage line. Here a flag shows no
value, an argument its metavar alone, and the usage line the arguments' metavars. Every other option
states its metavar where it is defined (tests/test_cli.py fails on any help that shows a type)."""

from __future__ import annotations

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup


class _ReadableParams:
    def get_params(self, ctx):
        params = super().get_params(ctx)  # with the help option
        for p in params:
            if getattr(p, "is_flag", False) and p.metavar is None:
                p.metavar = ""  # a flag takes no value: nothing to name
            elif isinstance(p, TyperArgument):
                p.display_type_rich = _no_type  # the name column shows its metavar already
        return params


def _no_type(ctx) -> None:
    return None


class ReadableCommand(_ReadableParams, TyperCommand):
    def collect_usage_pieces(self, ctx) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for p in self.get_params(ctx):
            if isinstance(p, TyperArgument):
                name = (p.metavar or p.name.upper()) + ("..." if p.nargs != 1 else "")
                pieces.append(name if p.required else f"[{name}]")
        return pieces


class ReadableGroup(_ReadableParams, TyperGroup):
    pass


class ReadableTyper(typer.Typer):
    """A typer app whose commands and groups print readable help."""

    def __init__(self, **kwargs):
        kwargs.setdefault("cls", ReadableGroup)
        super().__init__(**kwargs)

    def command(self, *args, **kwargs):
        kwargs.setdefault("cls", ReadableCommand)
        return super().command(*args, **kwargs)
