"""Tests of the documentation: README size, links, and no references outside the repo."""

from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md')),
         ROOT / 'bags' / 'README.md', ROOT / 'dr_stereo_ros' / 'weights' / 'README.md']
LINK = re.compile(r'\]\(([^)\s]+)\)')
README_LIMIT_BYTES = 10 * 1024


def test_readme_stays_within_10_kb():
    """The README is for users; details go to docs/."""
    size = len((ROOT / 'README.md').read_bytes())
    assert size <= README_LIMIT_BYTES, (
        f'README.md is {size} bytes (limit {README_LIMIT_BYTES}): move detail to docs/')


@pytest.mark.parametrize('page', PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_at_files_in_the_repository(page):
    """Every relative Markdown link names an existing file inside the repository."""
    for target in LINK.findall(page.read_text(encoding='utf-8')):
        if re.match(r'[a-z]+:', target) or target.startswith('#'):
            continue
        path = (page.parent / target.split('#')[0]).resolve()
        assert path.exists(), f'{page.name}: link {target!r} points at nothing'
        assert ROOT in path.parents, f'{page.name}: link {target!r} leaves the repository'


def test_nothing_cites_files_outside_the_repository():
    """No page, module, test or script cites a design note or folder outside the repo."""
    folders = ('dr_stereo_ros', 'test', 'scripts', 'docs', 'bags', 'config', 'launch')
    files = [ROOT / name for name in ('README.md', 'requirements.txt', 'setup.py',
                                      'package.xml')]
    files += [path for folder in folders for path in (ROOT / folder).rglob('*')
              if path.suffix in ('.py', '.md', '.sh', '.txt', '.yaml', '.xml')]
    needles = ('DESIGN' + '.md', '../' + 'shared')
    cited = [f'{path.relative_to(ROOT)}: {needle}' for path in files for needle in needles
             if needle in path.read_text(encoding='utf-8', errors='replace')]
    assert not cited
