"""YAML files validated by a pydantic model: one line that names the file and every problem in it,
each with its line, its place (a recipe step by name), and for an unknown key the likely intended one.
A caller with checks of its own (recipes/validate.py) adds its problems to the model's before saying them."""

from __future__ import annotations

import difflib
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from demo2robot.errors import InputError

M = TypeVar("M", bound=BaseModel)


@dataclass
class YamlFile:
    """A parsed YAML file: its data, and its node tree for the line of any place in it."""
    path: Path
    data: object
    root: object  # yaml.Node, or None for an empty file

    def line(self, loc: tuple) -> int | None:
        return _line(self.root, loc)

    def place(self, loc: tuple) -> str:
        return _place(self.data, loc)


Problem = tuple  # (line or None, text): sorted by line, said as "line N: text"


def read_yaml(path: str | Path, what: str) -> YamlFile:
    """The file's data and nodes; a missing file or a YAML syntax error is the one problem said."""
    import yaml
    path = Path(path)
    if not path.is_file():
        raise InputError(path, f"no such {what}")
    text = path.read_text()
    try:
        return YamlFile(path, yaml.safe_load(text), yaml.compose(text))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(path, f"not valid YAML ({where}{problem})") from None


def validate_yaml(doc: YamlFile, model: type[M]) -> tuple[M | None, list[Problem]]:
    """The model, or None and every problem the model finds in the file."""
    try:
        return model.model_validate(doc.data), []
    except ValidationError as exc:
        return None, describe_errors(exc, doc.data, doc.root, model)


def say_problems(problems: list[Problem]) -> str:
    """In file order, one line: 'line 3: ...; line 12: ...'."""
    ordered = sorted(problems, key=lambda p: (p[0] is None, p[0] or 0))
    return "; ".join(f"line {line}: {text}" if line else text for line, text in ordered)


def load_yaml_model(path: str | Path, model: type[M], what: str) -> M:
    doc = read_yaml(path, what)
    value, problems = validate_yaml(doc, model)
    if problems:
        raise InputError(doc.path, say_problems(problems))
    return value


def describe_errors(exc: ValidationError, data, root, model: type[BaseModel]) -> list[Problem]:
    """Every problem with its line; an unknown key beside a missing one is one misspelling."""
    errors = exc.errors()
    missing: dict[tuple, list[str]] = {}
    for e in errors:
        if e["type"] == "missing":
            missing.setdefault(tuple(e["loc"][:-1]), []).append(str(e["loc"][-1]))
    guesses, explained = {}, set()
    for e in errors:
        if e["type"] == "extra_forbidden":
            loc = tuple(e["loc"])
            parent = loc[:-1]
            known = missing.get(parent) or _fields_at(model, parent)
            guess = difflib.get_close_matches(str(loc[-1]), known, n=1, cutoff=0.6)
            guesses[loc] = (guess[0] if guess else None, known)
            if guess and guess[0] in missing.get(parent, []):
                explained.add(parent + (guess[0],))
    out = []
    for e in errors:
        loc = tuple(e["loc"])
        if loc in guesses:
            guess, known = guesses[loc]
            hint = f" (did you mean {guess!r}?)" if guess else (f" (known: {', '.join(known)})" if known else "")
            out.append((_line(root, loc), f"{_place(data, loc)}: unknown key{hint}"))
        elif e["type"] == "missing":
            if loc not in explained:
                out.append((_line(root, loc[:-1]), f"{_place(data, loc)}: missing (required)"))
        else:
            out.append((_line(root, loc), f"{_place(data, loc)}: {e['msg']}"))
    return out


def _place(data, loc: tuple) -> str:
    """'steps.0.moves.0.offset' -> "step 'peel' moves[0].offset": a step is named as its file names it."""
    parts, node = [], data
    for i, key in enumerate(loc):
        if isinstance(node, list) and isinstance(key, int):
            item = node[key] if key < len(node) else None
            name = item.get("name") if isinstance(item, dict) else None
            parent = str(loc[i - 1]) if i else ""
            label = f"{parent.rstrip('s')} {name!r}" if name and parent else f"{parent}[{key}]"
            if parts and parent:
                parts[-1] = label
            else:
                parts.append(label)
            node = item
        else:
            parts.append(str(key))
            node = node.get(key) if isinstance(node, dict) else None
    return ".".join(parts) if parts else "(top level)"


def _line(root, loc: tuple) -> int | None:
    """1-based line of the YAML node at `loc` (the key for a mapping entry), or its nearest parent's."""
    import yaml
    node, line = root, (root.start_mark.line + 1 if root is not None else None)
    for key in loc:
        if isinstance(node, yaml.MappingNode):
            hit = next(((k, v) for k, v in node.value if k.value == str(key)), None)
            if hit is None:
                break
            line, node = hit[0].start_mark.line + 1, hit[1]
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
            line = node.start_mark.line + 1
        else:
            break
    return line


def _fields_at(model: type[BaseModel], loc: tuple) -> list[str]:
    """The field names the model accepts at `loc` (through nested models, lists and dicts)."""
    t: object = model
    for key in loc:
        t = _unwrap(t)
        if isinstance(t, type) and issubclass(t, BaseModel):
            field = t.model_fields.get(str(key))
            if field is None:
                return []
            t = field.annotation
        elif typing.get_origin(t) in (list, tuple) and isinstance(key, int):
            t = typing.get_args(t)[0]
        elif typing.get_origin(t) is dict:
            t = typing.get_args(t)[1]
        else:
            return []
    t = _unwrap(t)
    return list(t.model_fields) if isinstance(t, type) and issubclass(t, BaseModel) else []


def _unwrap(t):
    """Optional[X] / X | None -> X."""
    args = [a for a in typing.get_args(t) if a is not type(None)]
    if typing.get_origin(t) in (typing.Union, getattr(__import__("types"), "UnionType", None)) and len(args) == 1:
        return args[0]
    return t
