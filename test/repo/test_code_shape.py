"""The package reads as a product: short docstrings, short functions, commands apart."""

import ast
from pathlib import Path
from typing import Iterator, Tuple

PACKAGE = Path(__file__).resolve().parents[2] / 'dr_stereo_ros'
SETUP = PACKAGE.parent / 'setup.py'

MAX_DOCSTRING_SHARE = 0.15
MAX_FUNCTION_LINES = 90


def _trees() -> Iterator[Tuple[Path, str, ast.AST]]:
    for path in sorted(PACKAGE.rglob('*.py')):
        source = path.read_text()
        yield path, source, ast.parse(source, str(path))


def _docstring_lines(tree: ast.AST) -> int:
    lines = 0
    kinds = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
    for node in ast.walk(tree):
        if isinstance(node, kinds) and ast.get_docstring(node, clean=False) is not None:
            first = node.body[0]
            lines += first.end_lineno - first.lineno + 1
    return lines


def test_docstrings_are_at_most_a_sixth_of_the_package():
    total = docs = 0
    for _, source, tree in _trees():
        total += source.count('\n')
        docs += _docstring_lines(tree)
    assert docs <= MAX_DOCSTRING_SHARE * total, (
        f'docstrings are {docs} of {total} lines ({100 * docs / total:.1f} %, limit '
        f'{100 * MAX_DOCSTRING_SHARE:.0f} %): state contracts; move notes to docs/')


def test_no_function_is_longer_than_90_lines():
    long = [f'{path.relative_to(PACKAGE.parent)}:{node.lineno} {node.name} '
            f'({node.end_lineno - node.lineno + 1} lines)'
            for path, _, tree in _trees() for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, 'split these functions:\n' + '\n'.join(long)


def test_every_console_script_lives_in_commands():
    tree = ast.parse(SETUP.read_text())
    scripts = [node.value for node in ast.walk(tree)
               if isinstance(node, ast.Constant) and isinstance(node.value, str)
               and ' = dr_stereo_ros.' in node.value]
    assert len(scripts) >= 9
    outside = [s for s in scripts if not s.split(' = ')[1].startswith('dr_stereo_ros.commands.')]
    assert not outside, outside
