"""
The allowed import directions between the package's parts, read from the source.

Every ``import`` of every module (also the lazy ones inside functions) is parsed with
``ast``, so nothing is imported or run. A part is a subpackage (``data/``) or a
top-level module (``geometry.py``). Each part may import only the parts its row of
:data:`ALLOWED` names; the table itself must have no cycle, so the parts form layers.
"""

import ast
from pathlib import Path
from typing import Dict, FrozenSet, Iterator, List, Tuple

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / 'dr_stereo_ros'

_BASE = frozenset()
_DATA = frozenset({'geometry'})
_MODEL = frozenset()
_INFERENCE = frozenset({'model', 'data', 'geometry'})  # data: int8 calibration pairs
_PROCESSING = frozenset({'inference', 'model', 'geometry', 'transport'})

#: Leaf modules that import nothing of the package and that every part may use.
EVERYWHERE = frozenset({'ranges', 'sparsification', 'stage_errors'})

#: part -> the parts it may import (besides EVERYWHERE). Lower layers first.
ALLOWED: Dict[str, FrozenSet[str]] = {
    # Leaves: import nothing from the package.
    'ranges': _BASE,
    'sparsification': _BASE,
    'stage_errors': _BASE,
    'geometry': _BASE,
    'help_text': _BASE,
    'visualization': _BASE,
    'transport': _BASE,
    'model': _MODEL,
    # Data: pairs, formats, datasets, the synthetic generator.
    'data': _DATA,
    # The network at run time.
    'inference': _INFERENCE,
    # The ROS-free processing core, and its drivers.
    'processing': _PROCESSING,
    'ros': frozenset({'processing', 'transport'}),
    'replay': frozenset({'processing', 'ros', 'visualization'}),  # ros: the live sender
    'batch': frozenset({'replay', 'processing', 'inference', 'transport'}),
    # Offline work on pairs: neither imports the other.
    'training': frozenset({'data', 'model', 'inference', 'geometry'}),
    'evaluation': frozenset({'data', 'inference', 'visualization'}),
    # Adaptation to unlabeled recordings: trains and scores on pairs from bags.
    'adaptation': frozenset({'training', 'evaluation', 'data', 'model', 'inference',
                             'replay', 'processing'}),
    # The benchmarks measure everything, the node included.
    'benchmark': frozenset({'batch', 'ros', 'processing', 'evaluation', 'data', 'model',
                            'inference', 'geometry'}),
}
#: The command-line tools (one module per console script) compose every part below;
#: no part imports them.
ALLOWED['commands'] = frozenset(ALLOWED)


def _allowed(part: str) -> FrozenSet[str]:
    if part in EVERYWHERE:  # a leaf imports nothing of the package, other leaves included
        return ALLOWED.get(part, frozenset())
    return ALLOWED.get(part, frozenset()) | EVERYWHERE


def _parts() -> List[str]:
    names = [p.name for p in PACKAGE.iterdir() if (p / '__init__.py').is_file()]
    names += [p.stem for p in PACKAGE.glob('*.py') if p.name != '__init__.py']
    return sorted(names)


def _imports(path: Path) -> Iterator[Tuple[int, str]]:
    """Yield (line, absolute module) of every dr_stereo_ros import in ``path``."""
    rel = path.relative_to(PACKAGE.parent).with_suffix('')
    package = list(rel.parts[:-1])  # a module's package; an __init__'s own package
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ''
            if module == PACKAGE.name:  # from dr_stereo_ros import x / from .. import x
                for alias in node.names:
                    yield node.lineno, f'{module}.{alias.name}'
            else:
                yield node.lineno, module


def _part_of(module: str) -> str:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 and parts[0] == PACKAGE.name else ''


def _edges() -> Iterator[Tuple[str, str, str]]:
    """Yield (importing part, imported part, 'file:line imports module')."""
    for path in sorted(PACKAGE.rglob('*.py')):
        source = _part_of('.'.join(path.relative_to(PACKAGE.parent).with_suffix('').parts))
        for line, module in _imports(path):
            target = _part_of(module)
            if target and target != source:
                where = f'{path.relative_to(PACKAGE.parent)}:{line} imports {module}'
                yield source, target, where


def test_every_part_has_a_row():
    missing = [p for p in _parts() if p not in ALLOWED]
    assert not missing, (f'{missing}: new parts of the package; add a row to ALLOWED in '
                         'test/test_architecture.py naming what each may import')


def test_the_table_has_no_cycle():
    order, state = [], {}

    def visit(part: str, path: Tuple[str, ...]) -> None:
        if state.get(part) == 'done':
            return
        assert state.get(part) != 'open', f'import cycle in ALLOWED: {" -> ".join(path)}'
        state[part] = 'open'
        for lower in sorted(_allowed(part)):
            visit(lower, path + (lower,))
        state[part] = 'done'
        order.append(part)

    for part in ALLOWED:
        visit(part, (part,))
    assert set(order) == set(ALLOWED)


def test_imports_follow_the_allowed_directions():
    bad = [f'{where}: {source} may not import {target} (allowed: '
           f'{", ".join(sorted(_allowed(source))) or "nothing"})'
           for source, target, where in _edges() if target not in _allowed(source)]
    assert not bad, 'imports against the layering:\n' + '\n'.join(bad)


@pytest.mark.parametrize('lower, upper', [('training', 'evaluation'),
                                          ('evaluation', 'training'),
                                          ('data', 'training'), ('geometry', 'processing')])
def test_the_named_layers_stay_apart(lower, upper):
    """The cycles this table replaced: none of these imports exists, lazy ones included."""
    found = [where for source, target, where in _edges() if (source, target) == (lower, upper)]
    assert not found, '\n'.join(found)


def test_nothing_imports_the_commands():
    """The commands are the top layer: no part's row names them, and no import does."""
    assert not [part for part, lower in ALLOWED.items() if 'commands' in lower]
    found = [where for _, target, where in _edges() if target == 'commands']
    assert not found, '\n'.join(found)


def test_the_checker_sees_relative_lazy_and_package_imports():
    """The parser resolves ``..x``, ``from .. import x`` and imports inside functions."""
    module = PACKAGE / 'evaluation' / 'evaluate.py'
    found = {m for _, m in _imports(module)}
    assert 'dr_stereo_ros.visualization' in found  # from .. import visualization
    assert 'dr_stereo_ros.inference.uncertainty_map' in found  # lazy, inside a method
    assert 'dr_stereo_ros.data.pair' in found
