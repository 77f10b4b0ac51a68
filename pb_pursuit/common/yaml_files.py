"""Reading the project's YAML files (randomisation and latency specs, calibrations) so that no file, however
wrong, does worse than a one-line ValueError naming it: aliases refused (a few hundred bytes of nested aliases
expand to gigabytes), duplicate keys refused (YAML would keep the last silently), an empty file refused (it is
not "no settings"), and syntax and encoding errors reported with the file and line."""
from __future__ import annotations

import reprlib
from pathlib import Path

import yaml

from pb_pursuit.common.text_files import read_text

_excerpt = reprlib.Repr()
_excerpt.maxstring, _excerpt.maxother, _excerpt.maxlist, _excerpt.maxdict = 60, 60, 6, 6


def excerpt(value) -> str:
    """A bounded repr of ``value`` for error messages."""
    return _excerpt.repr(value)


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases and without duplicate keys."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.events.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.constructor.ConstructorError(None, None, "aliases (*name) are not accepted", mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def read_yaml(path: str | Path, what: str):
    """The document in the YAML file ``path`` (``what`` names it in errors); ValueError for a missing, empty,
    undecodable or malformed file, naming the file and, where it can, the line."""
    path = Path(path)
    text = read_text(path, f"{what} file")
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a safe loader, stricter still)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f", line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"{what} file {path}{where}: {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{what} file {path} is not valid YAML: {excerpt(str(exc))}") from None
    if data is None:
        raise ValueError(f"{what} file {path} is empty; write the settings, or pass 'none'")
    return data


def parse_yaml_value(text: str, what: str):
    """A scalar written as YAML on a command line (``3000``, ``best``, ``1.0e-4``); ValueError naming ``what``
    for anything else (a mapping, a list, a syntax error)."""
    try:
        value = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a safe loader, stricter still)
    except yaml.YAMLError:
        raise ValueError(f"{what}: {excerpt(text)} is not a YAML value") from None
    if isinstance(value, (dict, list)) or value is None:
        raise ValueError(f"{what}: give one number or word, got {excerpt(text)}")
    return value
