"""The one YAML reader and writer of dags-slam: PyYAML with the YAML 1.2 core schema.

PyYAML resolves plain scalars by YAML 1.1, where ``1.0e12`` and ``1e-6`` are strings (a float
needs a dot and a signed exponent), ``yes`` / ``off`` are booleans, ``017`` is octal and
``1_000`` is a thousand. The engine's parser (serde_norway) follows YAML 1.2, so the same file
meant different things on the two sides. Every place in ``python/`` that reads or writes YAML goes
through :func:`loads` / :func:`load_file` / :func:`dumps`, which resolve plain scalars by the
YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1032-tag-resolution):

==========================  ==========================================
plain scalar                value
==========================  ==========================================
``1.0e12``, ``1e-6``,       float (``1.0e12``, ``1e-06``, ``-1500.0``)
``-1.5E+3``, ``.5``
``.inf``, ``-.Inf``,        float inf / -inf / nan
``.nan``
``42``, ``-7``, ``017``     int, decimal (``017`` is 17, not octal 15)
``0x1F``, ``0o17``          int 31, 15
``true``, ``False``         bool (only true / false in any of 3 casings)
``null``, ``~``, empty      None
``1_000``, ``yes``, ``on``  str (YAML 1.1 forms; a numeric field then
``0b101``, ``1:30``,        refuses them naming the field)
``2024-01-01``
==========================  ==========================================

The engine's serde_norway reads the same numbers with two differences, both for integer fields
only: it refuses ``017`` (leading zero) and reads ``0b101`` as 5; a float field reads ``017`` as
17.0 and refuses ``0x1F``. Configs should write plain decimals.

Parse errors raise :class:`YamlError` (a :class:`~dags_slam.errors.DagsError` and ValueError)
or the error class a caller passes, with the message ``<file>:<line>: invalid YAML (<problem>)``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Type, Union

import yaml

from dags_slam.errors import DagsError

PathLike = Union[str, Path]

__all__ = ["YamlError", "dumps", "load_file", "loads"]


class YamlError(DagsError, ValueError):
    """A YAML file cannot be read or parsed; the message names the file (and line)."""


_INT_DECIMAL = re.compile(r"^[-+]?[0-9]+$")
_INT_OCTAL = re.compile(r"^0o[0-7]+$")
_INT_HEX = re.compile(r"^0x[0-9a-fA-F]+$")
_FLOAT = re.compile(
    r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_BOOL = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_NULL = re.compile(r"^(?:~|null|Null|NULL|)$")

# First characters a plain scalar of each kind can start with (PyYAML's resolver index).
_INT_FIRST = list("-+0123456789")
_FLOAT_FIRST = list("-+.0123456789")


class _Resolver(yaml.resolver.BaseResolver):
    """Implicit tags of the YAML 1.2 core schema (null, bool, int, float; the rest str)."""


_Resolver.yaml_implicit_resolvers = {}
_Resolver.add_implicit_resolver("tag:yaml.org,2002:null", _NULL, ["~", "n", "N", ""])
_Resolver.add_implicit_resolver("tag:yaml.org,2002:bool", _BOOL, list("tTfF"))
_Resolver.add_implicit_resolver(
    "tag:yaml.org,2002:int", re.compile(f"{_INT_DECIMAL.pattern}|{_INT_OCTAL.pattern}|"
                                        f"{_INT_HEX.pattern}"), _INT_FIRST
)
_Resolver.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, _FLOAT_FIRST)


class _Constructor(yaml.constructor.SafeConstructor):
    """SafeConstructor with YAML 1.2 int and float values (no 1.1 octal, ``_`` or ``:``)."""

    def construct_yaml_int(self, node: yaml.Node) -> int:
        value = str(self.construct_scalar(node))
        if _INT_HEX.match(value):
            return int(value[2:], 16)
        if _INT_OCTAL.match(value):
            return int(value[2:], 8)
        return int(value, 10)

    def construct_yaml_float(self, node: yaml.Node) -> float:
        value = str(self.construct_scalar(node)).lower()
        return float(value.replace(".inf", "inf").replace(".nan", "nan"))


_Constructor.add_constructor("tag:yaml.org,2002:int", _Constructor.construct_yaml_int)
_Constructor.add_constructor("tag:yaml.org,2002:float", _Constructor.construct_yaml_float)


class _Loader(
    yaml.reader.Reader,
    yaml.scanner.Scanner,
    yaml.parser.Parser,
    yaml.composer.Composer,
    _Constructor,
    _Resolver,
):
    def __init__(self, stream: str) -> None:
        yaml.reader.Reader.__init__(self, stream)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        yaml.composer.Composer.__init__(self)
        _Constructor.__init__(self)
        _Resolver.__init__(self)


class _Dumper(
    yaml.emitter.Emitter,
    yaml.serializer.Serializer,
    yaml.representer.SafeRepresenter,
    _Resolver,
):
    """SafeDumper whose quoting follows the 1.2 resolver: a str such as ``"1e5"`` or ``"017"``
    is quoted so that it reads back as a str, here and in the engine."""

    def __init__(self, stream, **kwargs) -> None:  # noqa: ANN001 (PyYAML's signature)
        emitter_keys = ("canonical", "indent", "width", "allow_unicode", "line_break")
        serializer_keys = ("encoding", "explicit_start", "explicit_end", "version", "tags")
        yaml.emitter.Emitter.__init__(
            self, stream, **{k: v for k, v in kwargs.items() if k in emitter_keys}
        )
        yaml.serializer.Serializer.__init__(
            self, **{k: v for k, v in kwargs.items() if k in serializer_keys}
        )
        yaml.representer.SafeRepresenter.__init__(
            self,
            default_style=kwargs.get("default_style"),
            default_flow_style=kwargs.get("default_flow_style", False),
            sort_keys=kwargs.get("sort_keys", True),
        )
        _Resolver.__init__(self)


def loads(text: str, source: PathLike = "<string>", error: Type[Exception] = YamlError) -> Any:
    """Parse YAML text by the 1.2 core schema. A parse error raises ``error`` with
    ``<source>:<line>: invalid YAML (<problem>)``."""
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise error(f"{source}{where}: invalid YAML ({problem})") from err
    finally:
        loader.dispose()


def load_file(path: PathLike, what: str = "YAML file", error: Type[Exception] = YamlError) -> Any:
    """Read and parse a YAML file; an unreadable file raises ``error`` with
    ``<path>: cannot read <what> (<reason>)``, a parse error as :func:`loads`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise error(f"{path}: cannot read {what} ({err.strerror or err})") from err
    except UnicodeDecodeError as err:
        raise error(f"{path}: cannot read {what} (not UTF-8 text: {err.reason})") from err
    return loads(text, path, error)


def dumps(data: Any, sort_keys: bool = True) -> str:
    """YAML text of plain data (dict, list, str, int, float, bool, None), block style."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=sort_keys, allow_unicode=True)
