"""The mutation runner of ``make mutate`` (tools/mutate.py) on a tiny module of its own."""

import ast
import importlib.util
import pathlib
import random
import textwrap
import tomllib

import pytest

RUNNER = pathlib.Path(__file__).resolve().parents[1] / 'tools' / 'mutate.py'
CALC = '''\
"""A tiny module to mutate."""

LIMIT = 10


def midpoint(a, b):
    """Return the midpoint."""
    return (a + b) / 2


def clamp(value, low, high):
    """Clamp value to [low, high]."""
    if value < low:
        return low
    return value


def limited(value):
    return min(value, LIMIT)


def untested(flag):
    return not flag
'''
TESTS = """\
from tiny.calc import clamp, limited, midpoint


def test_midpoint():
    assert midpoint(2, 4) == 3


def test_clamp():
    assert clamp(-1, 0, 1) == 0
    assert clamp(0.5, 0, 1) == 0.5


def test_limit():
    assert limited(50) == 10
"""


@pytest.fixture(scope='module')
def mutate():
    spec = importlib.util.spec_from_file_location('mutate_under_test', RUNNER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sites_are_valid_changed_programs_that_keep_their_lines(mutate):
    source = CALC.encode()
    sites = mutate.find_sites('tiny/calc.py', source)
    changes = {(s.line, s.original, s.replacement) for s in sites}
    assert (8, '+', '-') in changes and (8, '/', '*') in changes and (8, '2', '3') in changes
    assert (13, '<', '<=') in changes and (3, '10', '11') in changes
    assert (23, 'not ', '') in changes
    # Nothing in docstrings; every mutant parses, differs, and keeps the line count.
    assert all(s.line not in (1, 7, 12) for s in sites)
    for site in sites:
        mutated = mutate.apply(source, site)
        assert ast.dump(ast.parse(mutated)) != ast.dump(ast.parse(source))
        assert mutated.count(b'\n') == source.count(b'\n')
    # Statements inside functions know their line; module-level ones run at import (0).
    assert {s.statement for s in sites if s.line == 3} == {0}
    assert {s.statement for s in sites if s.line == 13} == {13}


def test_sampling_is_deterministic_and_a_smaller_budget_draws_a_prefix(mutate):
    sites = mutate.find_sites('tiny/calc.py', CALC.encode())
    large = mutate.draw(sites, 5, random.Random('x:0'))
    assert mutate.draw(sites, 5, random.Random('x:0')) == large
    assert mutate.draw(sites, 3, random.Random('x:0')) == large[:3]
    assert len(set(large)) == 5


def test_an_obvious_mutant_is_killed_an_equivalent_one_survives(mutate, tmp_path):
    source = tmp_path / 'source'
    (source / 'tiny').mkdir(parents=True)
    (source / 'tiny' / '__init__.py').write_text('')
    (source / 'tiny' / 'calc.py').write_text(CALC)
    (source / 'test').mkdir()
    (source / 'test' / 'test_calc.py').write_text(textwrap.dedent(TESTS))
    snapshot = mutate.make_snapshot(tmp_path / 'snapshot', source, ('tiny', 'test'))
    files = ('test/test_calc.py',)
    base = mutate.baseline(snapshot, list(files), tmp_path / 'out', packages=('tiny',))
    assert base['failed'] == [] and len(base['tests']['test/test_calc.py']) == 3
    sites = {(s.line, s.original, s.replacement): s
             for s in mutate.find_sites('tiny/calc.py', CALC.encode())}

    def outcome(key):
        return mutate.run_mutant(sites[key], files, snapshot, base)
    killed = outcome((8, '+', '-'))
    assert killed.status == 'killed' and killed.tests == 1  # only test_midpoint runs it
    assert 'test_midpoint' in killed.detail
    # Import-time code: every test that runs code of the module.
    assert outcome((3, '10', '11')).status == 'killed'
    assert outcome((13, '<', '<=')).status == 'survived'  # clamp(low) is low either way
    assert outcome((23, 'not ', '')).status == 'not covered'
    # The snapshot's module is restored after each mutant.
    assert (snapshot / 'tiny' / 'calc.py').read_text() == CALC


def test_the_survivor_verdicts_parse_and_each_says_why():
    # make mutate refuses to report while tools/mutation_survivors.toml does not parse; every
    # entry is keyed as the report keys a survivor and carries a verdict and a reason.
    entries = tomllib.loads((RUNNER.parent / 'mutation_survivors.toml').read_text())['survivor']
    assert entries
    keys = [entry['key'] for entry in entries]
    assert len(keys) == len(set(keys))
    for entry in entries:
        path, code, change = entry['key'].split('|')
        assert (RUNNER.parents[1] / path).exists(), path
        assert code and ' -> ' in change
        assert entry['verdict'] in ('equivalent', 'tracked')
        assert len(entry['why']) > 20
