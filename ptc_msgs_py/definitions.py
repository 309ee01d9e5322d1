"""Complete ``ros2msg`` message definitions, built the way rosbag2 builds them.

rosbag2 (``rosbag2_storage_mcap``'s / ``rosbag2_cpp``'s local message definition source) stores
in each MCAP Schema record the *installed* ``.msg`` file of the type, verbatim (comments,
constants, default values, bounded strings and arrays all kept as written), followed by every
message type it depends on, each once, as::

    <root .msg text>
    \\n================================================================================\\n
    MSG: std_msgs/Header\\n
    <Header.msg text>
    \\n================================================================================\\n
    MSG: builtin_interfaces/Time\\n
    <Time.msg text>

Dependencies are found with rosbag2's regular expression over the text (a line's first word
that is not a primitive type; names without a package are relative to the containing
package), sorted lexicographically (rosbag2 keeps them in a ``std::set``), and appended
depth-first: a dependency's own dependencies follow it immediately, a type already appended
is not repeated. The root keeps the name ``pkg/msg/Name``; dependencies are written as
``pkg/Name`` (how they are spelled in the ``.msg`` files).

The files are found through ament_index (``get_package_share_directory(pkg)/msg/Name.msg``),
so the package prefix must be on ``AMENT_PREFIX_PATH`` (this interpreter's prefix is added
when missing).
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

from ptc_controller.core.paths import ensure_ament_prefix

SEPARATOR = '=' * 80

# rosbag2: "foo_msgs/Bar" or "foo_msgs/msg/Bar"
_TYPENAME_RE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# rosbag2: the field type of each line ("foo_msgs/Bar" in "foo_msgs/Bar[] bar"); Python's `^`
# (no MULTILINE) and `\s` behave like std::regex's ECMAScript grammar here.
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
# rosbag2's list, plus wstring (rosbag2 would look for a 'pkg/wstring.msg' and fall back to IDL)
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})


class DefinitionNotFoundError(LookupError):
    """No installed ``.msg`` file for a type (package not on AMENT_PREFIX_PATH, or no such type)."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """'sensor_msgs/msg/JointState' or 'sensor_msgs/JointState' -> ('sensor_msgs', 'msg', 'JointState')."""
    match = _TYPENAME_RE.match(type_name)
    if not match:
        raise ValueError(f'not a ROS message type name: {type_name!r}')
    package, namespace, name = match.groups()
    return package, (namespace or 'msg/').rstrip('/'), name


def msg_path(type_name: str) -> Path:
    """The installed ``.msg`` file of ``type_name``."""
    # deferred: ament_index only when a definition is looked up (pure tools import this)
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    ensure_ament_prefix()  # this interpreter's prefix (the venv) holds the message packages
    package, namespace, name = split_type_name(type_name)
    try:
        share = get_package_share_directory(package)
    except (PackageNotFoundError, LookupError) as exc:
        raise DefinitionNotFoundError(f'{type_name}: package {package!r} not found on '
                                      f'AMENT_PREFIX_PATH ({exc})') from exc
    path = Path(share) / namespace / f'{name}.msg'
    if not path.is_file():
        raise DefinitionNotFoundError(f'{type_name}: no {path}')
    return path


# Types the recorder writes itself although no wheel installs them (tf2_msgs has no PyPI
# wheel): their .msg text, verbatim from the ROS source (ros2/geometry2, Jazzy). The installed
# file wins when there is one (a ROS install).
BUNDLED = {
    ('tf2_msgs', 'TFMessage'): 'geometry_msgs/TransformStamped[] transforms\n',
}


@functools.lru_cache(maxsize=None)
def msg_text(type_name: str) -> str:
    """The text of the installed ``.msg`` file, verbatim (or the bundled copy, see BUNDLED)."""
    try:
        return msg_path(type_name).read_text(encoding='utf-8')
    except DefinitionNotFoundError:
        package, _, name = split_type_name(type_name)
        if (package, name) in BUNDLED:
            return BUNDLED[(package, name)]
        raise


def dependencies(text: str, package: str) -> list[str]:
    """Message types ``text`` refers to, as 'pkg/Name', sorted (rosbag2's parse_msg_dependencies)."""
    deps = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


def delimiter(type_name: str) -> str:
    return f'{SEPARATOR}\nMSG: {type_name}\n'


@functools.lru_cache(maxsize=None)
def full_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` with every dependency appended once."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f'message definition of {type_name} nests too deep')
        text = msg_text(name)
        package = split_type_name(name)[0]
        result = text
        for dep in dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + delimiter(dep) + append(dep, depth - 1)
        return result

    return append(type_name, 50)


def first_field_type(type_name: str) -> str | None:
    """Type of the first (non-constant) field of ``type_name`` as 'pkg/Name' or primitive name.

    The recorder uses it to know whether the CDR payload starts with a stamp (std_msgs/Header or
    builtin_interfaces/Time).
    """
    package = split_type_name(type_name)[0]
    for line in msg_text(type_name).splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or '=' in parts[1] or (len(parts) > 2 and parts[2].startswith('=')):
            continue  # a constant: "int32 ARROW=0" / "int32 ARROW = 0"
        field_type = re.sub(r'\[.*\]$', '', parts[0])
        if field_type in PRIMITIVE_TYPES or field_type.startswith(('string<', 'wstring<')):
            return field_type
        return field_type if '/' in field_type else f'{package}/{field_type}'
    return None


STAMP_TYPES = ('std_msgs/Header', 'builtin_interfaces/Time')


def starts_with_stamp(type_name: str) -> bool:
    """True when the CDR payload of ``type_name`` begins with a builtin_interfaces/Time."""
    return first_field_type(type_name) in STAMP_TYPES
