"""Reading YAML config files into :class:`~gimbal_jax.config.root.Config`."""
from __future__ import annotations

import os
from typing import Any

import yaml

from .root import Config
from .schema import ConfigError, parse


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys instead of silently keeping the last."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"expected a plain key, found an unhashable "
                f"{type(key).__name__} key", key_node.start_mark) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen[key] = True
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_mapping)


def _check_depth(text: str, path: str, max_depth: int) -> None:
    """Refuse nesting deeper than ``max_depth`` before the parser recurses into it
    (PyYAML's composer is recursive: 10⁵ levels end in RecursionError)."""
    depth = 0
    try:
        for ev in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > max_depth:
                    mark = ev.start_mark
                    raise ConfigError("", f"line {mark.line + 1}: nested deeper than "
                                          f"{max_depth} levels", file=path)
            elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
    except yaml.YAMLError:
        return   # the parse proper reports it, with its position


def read_yaml(path: str | os.PathLike) -> Any:
    """Parse a YAML file; any I/O or syntax problem becomes a :class:`ConfigError`."""
    from .. import limits
    path = os.fspath(path)
    try:
        size = os.path.getsize(path) if os.path.isfile(path) else 0
        if size > limits.MAX_YAML_BYTES:
            raise ConfigError("", f"{size} bytes: larger than the maximum "
                                  f"{limits.MAX_YAML_BYTES} for a YAML config or spec", file=path)
        with open(path, encoding="utf-8") as fh:
            text = fh.read(limits.MAX_YAML_BYTES + 1)
        _check_depth(text, path, limits.MAX_YAML_DEPTH)
        return yaml.load(text, Loader=_UniqueKeyLoader)
    except FileNotFoundError:
        raise ConfigError("", "file not found", file=path) from None
    except IsADirectoryError:
        raise ConfigError("", "expected a YAML file, found a directory", file=path) from None
    except OSError as e:  # permission denied, a file used as a folder, ...
        raise ConfigError("", f"cannot read ({e.strerror or e})", file=path) from None
    except UnicodeDecodeError as e:
        raise ConfigError("", f"not UTF-8 text ({e.reason})", file=path) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(e, "problem", None) or str(e)
        raise ConfigError("", f"invalid YAML: {where}{problem}", file=path) from None


def load_config(path: str | os.PathLike, cls: type = Config, *, checks: bool = True) -> Any:
    """Load and validate a config file into ``cls`` (default: the full :class:`Config`).

    A full config also goes through the units and plausibility rules
    (:mod:`.plausibility`, unless ``checks=False``): a contradiction is a ConfigError, an
    implausible value a :class:`~.plausibility.PlausibilityWarning`; and it records which
    sections the file left out (:func:`.sections.defaults_taken`)."""
    data = read_yaml(path)
    try:
        cfg = parse(cls, data)
    except ConfigError as e:
        raise e.with_file(os.fspath(path)) from None
    if cls is Config:
        from . import sections
        sections.record(cfg, data)
        if checks:
            from .plausibility import check_config
            check_config(cfg, os.fspath(path))
    return cfg


def config_variant(config, changes: dict):
    """A validated top-level config with some keys changed: ``changes`` maps key paths
    (tuples of section names and the key, e.g. ``("hardware", "base_imu", "delay_s")``)
    to values; the result is parsed and checked like a file (one ConfigError)."""
    from .root import Config
    from .schema import parse, to_dict

    data = to_dict(config)
    for path, value in changes.items():
        node = data
        for k in path[:-1]:
            nxt = node.get(k)
            node[k] = nxt = dict(nxt) if isinstance(nxt, dict) else {}
            node = nxt
        node[path[-1]] = value
    return parse(Config, data)
