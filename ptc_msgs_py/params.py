"""ROS 2 parameters of a ptc node, read from the command line BEFORE rclpy.init.

rclpy applies ``--params-file`` and ``-p`` only when a node is created, i.e. once it has
joined the graph; a node refusing a bad value then would have been seen half-configured. So
the nodes read those sources here themselves (with the YAML typing rcl uses), validate the
merged values, refuse with exit 2 before init, and then declare every parameter with the
validated value and ``ignore_override=True``: one source of truth, whatever rcl parsed too.

Sources, in rcl's order (later wins): each ``--params-file FILE`` (its ``ros__parameters``
entries whose node key matches the node: ``/**``, ``NAME``, ``/NAME``, ``/NS/NAME``, rcl's
``*``/``**`` wildcards), then each ``-p/--param name:=value``.
"""
import fnmatch

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

# rclpy's own parameters of every node (in a `ros2 param dump`): accepted, rclpy's to use
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')

def ros_sections(argv):
    """The tokens inside ``--ros-args ... [--]`` sections, in order."""
    out, inside = [], False
    for token in argv:
        if token == '--ros-args':
            inside = True
        elif token == '--' and inside:
            inside = False
        elif inside:
            out.append(token)
    return out


def _option_value(tokens, i, flag):
    if i + 1 >= len(tokens):
        raise ValueError(f'--ros-args {flag} needs a value')
    return tokens[i + 1]


def node_fqn(argv, default_name):
    """The node's fully qualified name after ``-r [NODE:]__node:=`` / ``__ns:=`` remaps."""
    tokens, name, ns = ros_sections(argv), default_name, '/'
    for i, token in enumerate(tokens):
        if token in ('-r', '--remap'):
            lhs, _, value = _option_value(tokens, i, token).partition(':=')
            target = lhs.rsplit(':', 1)[-1]      # '[NODE:]__node'
            if target == '__node':
                name = value
            elif target == '__ns':
                ns = value or '/'
    return ns.rstrip('/') + '/' + name


def parse_value(text):
    """A ``-p`` value typed as rcl types it (YAML: 3 int, 3.0 double, true bool, [..] list)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def flatten(values, prefix=''):
    """Nested YAML mappings -> dotted ROS parameter names (``topics: {goal: x}`` ->
    ``topics.goal``)."""
    out = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _node_entries(data, path, prefix=''):
    """(node key with its namespace, its ros__parameters) of every entry; rcl's nested form
    ``ns: {node: {ros__parameters: ...}}`` reads as ``/ns/node``."""
    for key, entry in data.items():
        name = prefix + '/' + str(key).strip('/')
        if not isinstance(entry, dict):
            raise ValueError(f'parameter file {path}: entry {name!r} must be '
                             '{ros__parameters: {...}}')
        if 'ros__parameters' not in entry:
            yield from _node_entries(entry, path, name)
        elif set(entry) != {'ros__parameters'} or not isinstance(entry['ros__parameters'],
                                                                  dict):
            raise ValueError(f'parameter file {path}: entry {name!r} must be exactly '
                             '{ros__parameters: {...}}')
        else:
            yield name, entry['ros__parameters']


def read_params_file(path, fqn):
    """{name: value} of a ``ros__parameters`` file for the node ``fqn`` ('/ptc_controller');
    a file without any entry for it gives {}. ValueError when it is no such file."""
    try:
        with open(path) as fh:
            data = yaml.safe_load(fh) or {}
    except OSError as exc:
        raise ValueError(f'parameter file {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'parameter file {path}: not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise ValueError(f'parameter file {path}: expected NODE: {{ros__parameters: ...}}')
    out = {}
    # wildcard entries first, so that the node's own entry wins (rcl's order)
    for key, values in sorted(_node_entries(data, path), key=lambda e: '*' not in e[0]):
        if fnmatch.fnmatchcase(fqn, key):
            out.update(flatten(values))
    return out


def command_line_parameters(argv, default_name):
    """[(source, {name: value})] from the ``--ros-args`` of ``argv``, in rcl's order."""
    tokens, fqn = ros_sections(argv), node_fqn(argv, default_name)
    files, singles = [], {}
    for i, token in enumerate(tokens):
        if token == '--params-file':
            path = _option_value(tokens, i, token)
            files.append((f'--params-file {path}', read_params_file(path, fqn)))
        elif token in ('-p', '--param'):
            rule = _option_value(tokens, i, token)
            name, sep, text = rule.partition(':=')
            if not sep or not name:
                raise ValueError(f'--ros-args {token} {rule!r}: expected name:=value')
            singles[name] = parse_value(text)
    return files + ([('-p', singles)] if singles else [])


def merge_sources(base, sources, known):
    """``base`` updated by each (source, {name: value}) in order. A name neither in ``known``
    nor one of rclpy's own (RCLPY_PARAMETERS: a ``ros2 param dump`` loads back) is refused,
    ValueError naming it and its source; rclpy's own are accepted and left to rclpy."""
    merged = dict(base)
    for source, values in sources:
        unknown = sorted(set(values) - set(known) - set(RCLPY_PARAMETERS))
        if unknown:
            raise ValueError(f'{source}: unknown parameter(s) {unknown}; known: '
                             f'{sorted(known)}')
        merged.update({k: v for k, v in values.items() if k in known})
    return merged


def descriptor(name, description, read_only=True, range_=None, **extra):
    """A ParameterDescriptor; ``range_`` = (low, high) floats or ints (inclusive)."""
    d = ParameterDescriptor(name=name, description=description, read_only=read_only, **extra)
    if range_ is not None and isinstance(range_[0], int):
        d.integer_range = [IntegerRange(from_value=range_[0], to_value=range_[1], step=1)]
    elif range_ is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(range_[0]),
                                                     to_value=float(range_[1]), step=0.0)]
    return d


def declare_all(node, specs):
    """Declare ``specs`` = [(name, value, descriptor)] with these (validated) values;
    the command line's overrides were merged into them already (module docstring)."""
    for name, value, desc in specs:
        node.declare_parameter(name, value, desc, ignore_override=True)
