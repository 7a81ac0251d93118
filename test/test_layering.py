"""The layers of docs/layout.md: what each folder may import; the core imports no adapter
library; the code is ruff-clean (the project's linter)."""

import ast
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'ergorow_ros'

CORE = ('errors', 'topics', 'rows', 'model', 'estimation', 'analytics', 'synth', 'stream')
ALLOWED = {
    'errors': set(),
    'topics': {'errors'},
    'rows': {'errors'},
    'model': {'errors', 'topics'},
    'estimation': {'errors', 'rows'},
    'analytics': {'errors', 'topics', 'model', 'estimation'},
    'synth': {'errors', 'topics', 'model', 'rows'},
    'stream': {'errors', 'topics', 'rows', 'model', 'estimation', 'analytics'},
    'bag': {'errors', 'topics'},
    'msgs': {*CORE, 'bag'},
    'viz': {*CORE},
    'offline': {*CORE, 'bag', 'msgs', 'viz'},
    'report': {*CORE, 'offline'},
    'lab': {*CORE, 'bag', 'msgs', 'offline'},
    'ros': {*CORE, 'bag', 'msgs', 'viz', 'offline', 'report'},
    'cli': {*CORE, 'bag', 'msgs', 'viz', 'offline', 'report', 'lab', 'ros'},
}
"""Layer -> the layers of the package it may import (besides itself and the package root,
``ergorow_ros.__version__``), the table of docs/layout.md."""

MESSAGES = {'builtin_interfaces', 'diagnostic_msgs', 'geometry_msgs', 'rosgraph_msgs',
            'sensor_msgs', 'std_msgs', 'visualization_msgs'}
NUMERIC = {'numpy', 'scipy', 'yaml'}
LIBRARIES = {
    **dict.fromkeys(CORE, NUMERIC),
    'bag': {'numpy', 'yaml', 'mcap', 'zstandard', 'lz4'},
    'msgs': {'numpy', 'rclpy.serialization', *MESSAGES},
    'viz': {'numpy', 'rerun', 'rerun_bindings', 'pyarrow'},
    'offline': {'numpy', 'tqdm'},
    'report': {'numpy', 'matplotlib', 'PIL'},
    'lab': {'numpy', 'yaml', 'ezc3d', 'ament_index_python'},
    'ros': {'numpy', 'rclpy', 'rcl_interfaces', *MESSAGES},
    'cli': set(),
}
"""Layer -> the libraries beyond the standard library it may import: a name, or for rclpy
the submodule (msgs may serialise messages but never create a node or an executor)."""

ADAPTERS = ('rclpy', 'mcap', 'mcap_ros2', 'rerun', 'matplotlib', 'rosbags', 'tqdm', 'pyarrow',
            *sorted(MESSAGES))


def _layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0].removesuffix('.py') if rel != Path('__init__.py') else 'ergorow_ros'


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path``, function-level and TYPE_CHECKING ones too.

    ``from ergorow_ros import x`` counts as ``ergorow_ros.x``; relative imports are resolved
    against the module's package.
    """
    package = ['ergorow_ros', *path.relative_to(PACKAGE).parts[:-1]]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = '.'.join(package[:len(package) - node.level + 1]) if node.level else ''
            module = '.'.join(p for p in (base, node.module or '') if p)
            if module == 'ergorow_ros':
                out += [(node.lineno, f'ergorow_ros.{alias.name}') for alias in node.names]
            else:
                out.append((node.lineno, module))
    return out


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob('*.py'))


def test_every_module_belongs_to_a_layer_of_the_table():
    layers = {_layer(path) for path in _modules()} - {'ergorow_ros'}
    assert layers == set(ALLOWED), ('a folder without a row in ALLOWED (and docs/layout.md)'
                                    f': {sorted(layers ^ set(ALLOWED))}')
    assert set(LIBRARIES) == set(ALLOWED)


@pytest.mark.parametrize('path', _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_follow_the_layer_table(path):
    layer = _layer(path)
    allowed = ALLOWED.get(layer, set())
    libraries = LIBRARIES.get(layer, set())
    bad = []
    for line, module in _imports(path):
        top, *rest = module.split('.')
        if top == 'ergorow_ros':
            target = rest[0] if rest and rest[0] != '__version__' else 'ergorow_ros'
            if target not in {layer, 'ergorow_ros', *allowed}:
                bad.append(f'line {line}: {module} ({layer} may import {sorted(allowed)})')
        elif top not in sys.stdlib_module_names and top != '__future__':
            name = module if top == 'rclpy' else top
            if not any(name == lib or name.startswith(f'{lib}.') for lib in libraries):
                bad.append(f'line {line}: {module} ({layer} may use {sorted(libraries)})')
    assert not bad, f'{path.relative_to(ROOT)}: ' + '; '.join(bad)


def test_pure_core_imports_no_adapter():
    core = [f'ergorow_ros.{".".join(p.relative_to(PACKAGE).with_suffix("").parts)}'
            .removesuffix('.__init__') for p in _modules() if _layer(p) in CORE]
    code = (f'import sys\nimport {", ".join(core)}\n'
            f'print(",".join(m for m in {ADAPTERS!r} if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=ROOT, timeout=120)
    assert out.stdout.strip() == '', f'the core pulled in {out.stdout.strip()}'


@pytest.mark.linter
def test_ruff_clean():
    ruff = Path(sys.executable).parent / 'ruff'
    result = subprocess.run([str(ruff), 'check', 'ergorow_ros', 'test', 'bench', 'tools'],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
