"""Errors that the CLI turns into one line on stderr and exit code 2."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input: a file that is missing, unreadable, or not what the command needs."""

    def __init__(self, path: str | Path | None, problem: str):
        self.path = None if path is None else str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)

    def __reduce__(self):  # pickled by bench workers: the default calls __init__ with the message alone
        return _rebuild, (type(self), self.args, self.__dict__)


def _rebuild(cls, args: tuple, state: dict) -> InputError:
    exc = cls.__new__(cls)  # not __init__: the subclasses take other arguments
    exc.args = args
    exc.__dict__.update(state)
    return exc
