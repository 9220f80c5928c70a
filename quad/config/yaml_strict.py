"""A strict YAML reader for params files: one clear message per problem, bounded work.

:func:`parse_yaml` turns the bytes of a params file into plain Python values, or raises
:class:`ConfigError` with one line. Refused, beyond malformed YAML:

- a file over ``MAX_BYTES``, a binary file (a NUL byte) and a file that is not UTF-8;
- aliases and anchors (``&a``, ``*a``, and so ``<<`` merges): a few kilobytes of nested aliases
  expand to gigabytes, and params.yaml never needs them;
- duplicate keys in a mapping (the message names the key and both lines): YAML's last-wins
  would let a stray second ``mass_kg`` change the robot without a word;
- nesting deeper than ``MAX_DEPTH`` and integers too long to convert.
"""

from __future__ import annotations

import yaml

from quad.config.fields import ConfigError, short

MAX_BYTES = 1 << 20          # a params file is a few kilobytes
MAX_DEPTH = 32               # params.yaml nests 4 deep


class StrictLoader(yaml.SafeLoader):
    """SafeLoader without aliases or anchors, without duplicate keys, with a nesting bound."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            kind = "alias" if isinstance(event, yaml.AliasEvent) else "anchor"
            raise ConfigError(f"line {event.start_mark.line + 1}: YAML {kind} {short(event.anchor)} refused "
                              "(params files may not use anchors, aliases or merges)")
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise ConfigError(f"line {event.start_mark.line + 1}: nested deeper than {MAX_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:
                raise ConfigError(f"line {key_node.start_mark.line + 1}: a key must be a name, "
                                  f"got {short(key)}") from None
            if first is not None:
                raise ConfigError(f"{short(key)}: duplicate key (lines {first} and {key_node.start_mark.line + 1})")
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def parse_yaml(data: bytes) -> object:
    """The parsed document of a params file's bytes. Raises ConfigError (one line, no file name)."""
    if len(data) > MAX_BYTES:
        raise ConfigError(f"too large: a params file may hold at most {MAX_BYTES} bytes")
    nul = data.find(b"\0")
    if nul >= 0:
        raise ConfigError(f"binary file (a NUL byte at offset {nul}), not YAML text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})") from None
    try:
        return yaml.load(text, Loader=StrictLoader)  # StrictLoader is a SafeLoader
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        raise ConfigError(f"malformed YAML: {where}{short(exc.problem or exc.context, 120, quote=False)}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"malformed YAML: {short(str(exc).splitlines()[0], 120, quote=False)}") from None
    except ConfigError:
        raise
    except (ValueError, RecursionError) as exc:       # e.g. an integer of more than 4300 digits
        raise ConfigError(f"unreadable value: {short(str(exc), 120, quote=False)}") from None
