"""What each field of a config dataclass means: the docstring written under it, as WorldModelConfig does.

Python keeps no attribute docstrings at run time, so they are read from the class's source. `main.py train
--show-config METHOD` prints them with the defaults, and a test requires one for every field of every agent
config, so a new field cannot go undocumented.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
from typing import Any


def field_docs(cls: type) -> dict[str, str]:
    """name -> the string literal right under the field, from `cls` and its dataclass bases (a subclass's
    own wins); a field without one is missing from the dict."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        class_def = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0]
        assert isinstance(class_def, ast.ClassDef)
        body = class_def.body
        for node, after in zip(body, body[1:]):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                docs[node.target.id] = inspect.cleandoc(after.value.value)
    return docs


def describe(config: Any, width: int = 100) -> list[str]:
    """One entry per field of the dataclass instance `config`: `name: type = value`, then its doc indented."""
    docs = field_docs(type(config))
    lines = []
    for f in dataclasses.fields(config):
        lines.append(f"  {f.name}: {f.type} = {getattr(config, f.name)!r}")
        doc = " ".join(docs.get(f.name, "(undocumented)").split())
        lines += textwrap.wrap(doc, width, initial_indent="      ", subsequent_indent="      ")
    return lines
