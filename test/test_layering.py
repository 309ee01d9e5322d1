"""The architecture, enforced: who may import whom, and the size and shape rules of the tree.

Layers (README "Layout"): ``ptc_controller.core`` is the pure math and the model (standard
library, numpy, pinocchio, yaml and itself only); ``ptc_msgs_py`` and ``ptc_sim`` may use the
core but never the controller node or the tools; ``ptc_controller.tools`` is imported by
nothing but itself and the tests. Every import is read with ``ast``, function-level ones
included, so a lazy import cannot hide a dependency.
"""
import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ('ptc_controller', 'ptc_sim', 'ptc_msgs_py')
CORE_THIRD_PARTY = {'numpy', 'pinocchio', 'yaml', 'numba'}  # numba: core/fast_*.py (issue 18)
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 60
# Report writers: long because they write one document top to bottom (issue 12 allows it).
REPORT_WRITERS = {'write_report', 'findings', 'run_details'}


def modules():
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob('*.py')):
            yield path


def dotted(path):
    rel = path.relative_to(REPO).with_suffix('')
    parts = rel.parts[:-1] if rel.name == '__init__' else rel.parts
    return '.'.join(parts)


def imports(path):
    """(imported module, line, inside a function?) for every import statement of a file."""
    tree = ast.parse(path.read_text())
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                found.extend((alias.name, child.lineno, in_function) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:  # relative import: resolve against this module's package
                    base = dotted(path).split('.')
                    base = base[:len(base) - child.level + (path.name == '__init__.py')]
                    name = '.'.join(base + ([child.module] if child.module else []))
                else:
                    name = child.module
                found.append((name, child.lineno, in_function))
                # `from pkg import module` imports pkg.module too
                found.extend((f'{name}.{alias.name}', child.lineno, in_function)
                             for alias in child.names)
            visit(child, inner)

    visit(tree, False)
    return found


def is_within(name, prefix):
    return name == prefix or name.startswith(prefix + '.')


def first_party(name):
    return name.split('.')[0] in PACKAGES


def test_the_tree_has_modules():
    found = [dotted(p) for p in modules()]
    for expected in ('ptc_controller.core.controller', 'ptc_controller.node.controller_node',
                     'ptc_controller.tools.cli', 'ptc_sim.world', 'ptc_msgs_py.topics'):
        assert expected in found


def test_the_import_reader_sees_function_level_and_relative_imports(tmp_path):
    """The rules below are only as good as the reader: check it on a known file."""
    pkg = tmp_path / 'ptc_sim'
    pkg.mkdir()
    path = pkg / 'probe.py'
    path.write_text('import os\n\ndef f():\n    from ptc_controller.tools import demo\n'
                    'from . import world\n')
    global REPO
    saved, REPO = REPO, tmp_path
    try:
        names = {(n, inside) for n, _, inside in imports(path)}
    finally:
        REPO = saved
    assert ('os', False) in names
    assert ('ptc_controller.tools.demo', True) in names
    assert ('ptc_sim.world', False) in names


def test_core_imports_only_stdlib_numpy_pinocchio_yaml_and_core():
    bad = []
    for path in modules():
        if not is_within(dotted(path), 'ptc_controller.core'):
            continue
        for name, line, _ in imports(path):
            top = name.split('.')[0]
            if first_party(name):
                ok = is_within(name, 'ptc_controller.core') or name == 'ptc_controller'
            else:
                ok = top in sys.stdlib_module_names or top in CORE_THIRD_PARTY
            if not ok:
                bad.append(f'{path.relative_to(REPO)}:{line} imports {name}')
    assert not bad, '\n'.join(bad)


def test_sim_and_msgs_never_import_the_controller_node_or_tools():
    bad = []
    for path in modules():
        if not dotted(path).startswith(('ptc_sim', 'ptc_msgs_py')):
            continue
        for name, line, _ in imports(path):
            if is_within(name, 'ptc_controller.node') or is_within(name, 'ptc_controller.tools'):
                bad.append(f'{path.relative_to(REPO)}:{line} imports {name}')
    assert not bad, '\n'.join(bad)


def test_only_tools_and_tests_import_tools():
    bad = []
    for path in modules():
        if is_within(dotted(path), 'ptc_controller.tools'):
            continue
        for name, line, _ in imports(path):
            if is_within(name, 'ptc_controller.tools'):
                bad.append(f'{path.relative_to(REPO)}:{line} imports {name}')
    assert not bad, '\n'.join(bad)


def test_the_core_never_imports_ros():
    """Also by its installed dependencies' names, in case a helper module is renamed."""
    for path in modules():
        if is_within(dotted(path), 'ptc_controller.core'):
            names = [n for n, _, _ in imports(path)]
            assert not [n for n in names if n.split('.')[0] in ('rclpy', 'pybullet', 'mcap')]


@pytest.mark.parametrize('path', list(modules()), ids=lambda p: str(p.relative_to(REPO)))
def test_module_shape(path):
    """One-sentence docstring first; at most ~450 lines; functions at most ~60 lines."""
    text = path.read_text()
    tree = ast.parse(text)
    assert ast.get_docstring(tree), f'{path.name} opens without a docstring'
    assert len(text.splitlines()) <= MAX_MODULE_LINES, f'{path.name}: over {MAX_MODULE_LINES} lines'
    long = [f'{node.name} ({node.end_lineno - node.lineno + 1} lines)'
            for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
            and node.name not in REPORT_WRITERS]
    assert not long, f'{path.name}: functions over {MAX_FUNCTION_LINES} lines: {long}'


@pytest.mark.parametrize('path', list(modules()), ids=lambda p: str(p.relative_to(REPO)))
def test_function_level_imports_say_why(path):
    """An import inside a function breaks a cycle or defers a heavy optional dependency, and
    a comment on its line or the line above says which."""
    lines = path.read_text().splitlines()

    def explained(line):
        """A comment on the line, or above it or above the block of imports it is part of."""
        i = line - 1
        if '#' in lines[i]:
            return True
        while i > 0 and (lines[i - 1].lstrip().startswith(('import ', 'from '))
                         or not lines[i - 1].strip()):
            i -= 1
            if '#' in lines[i]:
                return True
        return i > 0 and '#' in lines[i - 1]

    silent = [f'{path.name}:{line}'
              for name, line, inside in imports(path) if inside and not explained(line)]
    assert not sorted(set(silent)), f'function-level imports without a reason: {sorted(set(silent))}'
