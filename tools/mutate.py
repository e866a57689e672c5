"""
Mutation testing of the modules a controller depends on: does the suite notice planted bugs.

``make mutate`` (this script) plants one small change at a time (a mutant) in a copy of the
work tree, runs the tests that execute the changed line, and counts the mutant *killed* when a
test fails (or the run times out), *survived* when they all pass. The report, with every
survivor and its explanation, goes into docs/testing.md between its two report markers.

How it is kept fast enough for a small shared machine:

- Operators work on the syntax tree and edit only the changed token's characters, so line
  numbers stay and every mutant is a valid program (``OPERATORS``).
- The mutation sites of a module are sampled: at most ``budget`` per module, drawn by
  ``random.Random('<path>:<seed>')`` from the sorted list of sites, so the same source gives
  the same mutants on every machine.
- One baseline run under coverage, with a context per test, records which tests execute
  which line; a mutant runs only those tests of its module's test files (``MODULES``), with
  ``-x`` and a timeout of 3 times their baseline time plus 60 s. A mutant on a line no test
  executes survives as ``not covered`` without a run.
- numba kernels (``JIT_MODULES``) are not seen by coverage, and a mutated kernel would need a
  compilation of tens of seconds: their mutants run the module's whole test files with
  ``NUMBA_DISABLE_JIT=1``, the kernel as plain Python, with five times the timeout per test
  and three times that for the whole run.

Results are kept in ``out/mutation/results.json`` keyed by a hash of the mutated source, so an
interrupted run resumes, and ``--recheck`` runs the survivors again after tests were added.
"""

import argparse
import ast
from dataclasses import asdict, dataclass
import hashlib
import json
import os
import pathlib
import random
import re
import shutil
import subprocess
import sys
import time
import tomllib
from typing import Optional
import xml.etree.ElementTree as ElementTree

REPO = pathlib.Path(__file__).resolve().parents[1]
#: What the snapshot of the work tree holds (the tests read config/ and docs/ too, and import
#: the exact LP and the benchmark grasps from bench/).
SNAPSHOT_ITEMS = ('grasp_planner', 'msg_adapters', 'test', 'bench', 'config', 'docs', 'setup.cfg',
                  'setup.py', 'package.xml', 'resource', 'README.md')
#: Module (or package folder) -> the test files that stand for it.
MODULES = {
    'grasp_planner/core/forces.py': ('test/test_core_forces.py', 'test/test_core_force_targets.py',
                                     'test/test_core_force_solver_linearized.py',
                                     'test/test_force_answers.py', 'test/test_planner.py'),
    'grasp_planner/core/_socp_ipm.py': ('test/test_core_forces.py',),
    'grasp_planner/core/quality.py': ('test/test_core_quality.py',
                                      'test/test_core_quality_properties.py',
                                      'test/test_core_quality_fast.py',
                                      'test/test_core_search.py'),
    'grasp_planner/core/_hull_kernel.py': ('test/test_core_quality_fast.py',),
    'grasp_planner/core/wrench.py': ('test/test_core_contact.py', 'test/test_core_quality.py',
                                     'test/test_core_forces.py',
                                     'test/test_core_contact_model_hard_finger.py'),
    'grasp_planner/core/search.py': ('test/test_core_search.py',),
    'grasp_planner/core/search_fast.py': ('test/test_core_search.py',),
    'grasp_planner/core/robust.py': ('test/test_core_robust.py',),
    'grasp_planner/planning/planner.py': ('test/test_planner.py',
                                          'test/test_planning_pipeline.py',
                                          'test/test_node_robust.py',
                                          'test/test_planted_bugs.py'),
    'grasp_planner/planning/bandit.py': ('test/test_bandit.py', 'test/test_bandit_harness.py',
                                         'test/test_node_robust.py'),
    'grasp_planner/ros/node.py': ('test/test_node.py', 'test/test_reliability.py',
                                  'test/test_planted_bugs.py', 'test/test_first_day.py'),
    'msg_adapters': ('test/test_msg_adapters.py', 'test/test_msg_adapters_fuzz.py',
                     'test/test_fuzz_adapters_more.py', 'test/test_point_cloud.py'),
}
#: Entries of MODULES that stand for several files: the node is one class made of mixins, one
#: module each (grasp_planner/ros/node.py says which), mutated and reported as one module; the
#: planner is its module and the planning modules it was split into (its inputs, the pipeline,
#: the ranking cache, the result types, the worker); likewise the core modules that were split
#: along their seams (the force problem and its backends, the kernel's cones, the search's
#: bounds and their kernel, the robust samples and draws, the bandit's state file).
MODULE_GROUPS = {
    'grasp_planner/core/forces.py': ('grasp_planner/core/forces.py',
                                     'grasp_planner/core/_force_problem.py',
                                     'grasp_planner/core/_force_backend.py',
                                     'grasp_planner/core/_force_backends.py',
                                     'grasp_planner/core/_clarabel_backend.py',
                                     'grasp_planner/core/_interior_point.py',
                                     'grasp_planner/core/_linearized.py',
                                     'grasp_planner/core/_answer_check.py'),
    'grasp_planner/core/_socp_ipm.py': ('grasp_planner/core/_socp_ipm.py',
                                        'grasp_planner/core/_socp_cones.py'),
    'grasp_planner/core/quality.py': ('grasp_planner/core/quality.py',
                                      'grasp_planner/core/_fast_hull.py'),
    'grasp_planner/core/_hull_kernel.py': ('grasp_planner/core/_hull_kernel.py',
                                           'grasp_planner/core/_hull_build.py',
                                           'grasp_planner/core/_hull_linalg.py',
                                           'grasp_planner/core/_closure_lp.py'),
    'grasp_planner/core/search_fast.py': ('grasp_planner/core/search_fast.py',
                                          'grasp_planner/core/search_bounds.py',
                                          'grasp_planner/core/_search_kernel.py'),
    'grasp_planner/core/robust.py': ('grasp_planner/core/robust.py',
                                     'grasp_planner/core/_robust_sample.py',
                                     'grasp_planner/core/_perturb.py'),
    'grasp_planner/planning/bandit.py': ('grasp_planner/planning/bandit.py',
                                         'grasp_planner/planning/bandit_state.py'),
    'grasp_planner/planning/planner.py': ('grasp_planner/planning/planner.py',
                                          'grasp_planner/planning/inputs.py',
                                          'grasp_planner/planning/pipeline.py',
                                          'grasp_planner/planning/ranking_cache.py',
                                          'grasp_planner/planning/results.py',
                                          'grasp_planner/planning/worker.py'),
    'grasp_planner/ros/node.py': ('grasp_planner/ros/node.py', 'grasp_planner/ros/inputs.py',
                                  'grasp_planner/ros/publishing.py',
                                  'grasp_planner/ros/node_parameters.py',
                                  'grasp_planner/ros/diagnostics.py',
                                  'grasp_planner/ros/guards.py', 'grasp_planner/ros/stamps.py',
                                  'grasp_planner/ros/spin.py'),
}
#: Tests of the issue's planted bugs stand for several modules; they join each module's files.
EXTRA_TESTS = ('test/test_planted_bugs.py',)
#: Tests that compare a source file with its recorded SHA-256 (the numba cache guards): any
#: mutant of those files fails them by construction, which says nothing about behaviour, so
#: mutants never run them.
RECORD_TESTS = (
    'test/test_core_forces.py::'
    'test_the_kernel_is_cached_only_while_its_cone_operations_are_the_recorded_file',
    'test/test_core_quality_fast.py::'
    'test_the_hull_kernels_are_cached_only_while_their_callees_are_the_recorded_files')
#: Modules whose tests start ROS nodes (the slowest tests).
ROS_MODULES = ('grasp_planner/planning/planner.py', 'grasp_planner/ros/node.py',
               'grasp_planner/planning/bandit.py')
#: Modules whose functions numba compiles.
JIT_MODULES = ('grasp_planner/core/_socp_ipm.py', 'grasp_planner/core/_socp_cones.py',
               'grasp_planner/core/_hull_kernel.py', 'grasp_planner/core/_hull_build.py',
               'grasp_planner/core/_hull_linalg.py', 'grasp_planner/core/_closure_lp.py',
               'grasp_planner/core/_search_kernel.py')
#: Files of a package folder that are not mutated (type aliases, exception classes).
SKIP_FILES = ('_typing.py', 'errors.py', '__init__.py')
#: Mutants per module (a package folder shares its budget among its files by size): about
#: 130 in all, an hour on two shared cores; fewer where each mutant runs ROS node tests or the
#: kernel as plain Python.
DEFAULT_BUDGET = 15
BUDGETS = {'grasp_planner/ros/node.py': 6, 'grasp_planner/planning/planner.py': 8,
           'grasp_planner/planning/bandit.py': 8, 'grasp_planner/core/_socp_ipm.py': 4,
           'grasp_planner/core/_hull_kernel.py': 4,
           'msg_adapters': 16}
REPORT_START = '<!-- mutation-report:start (generated by make mutate) -->'
REPORT_END = '<!-- mutation-report:end -->'
NOTES = REPO / 'tools' / 'mutation_survivors.toml'


@dataclass(frozen=True)
class Site:
    """One mutant: where it is and what it changes (byte offsets into the source)."""

    path: str
    line: int
    operator: str
    start: int
    end: int
    original: str
    replacement: str

    @property
    def key(self) -> str:
        """Return the key of explanations: path, the line's code and the change."""
        return f'{self.path}|{self.code}|{self.original} -> {self.replacement}'

    code: str = ''
    #: First line of the enclosing statement (what coverage records), 0 when the change runs
    #: at import (module and class bodies, defaults): then every test of the module counts.
    statement: int = 0


# --- operators ------------------------------------------------------------------------------

COMPARISONS = {ast.Lt: ('<', '<='), ast.LtE: ('<=', '<'), ast.Gt: ('>', '>='),
               ast.GtE: ('>=', '>'), ast.Eq: ('==', '!='), ast.NotEq: ('!=', '=='),
               ast.Is: ('is', 'is not'), ast.IsNot: ('is not', 'is'),
               ast.In: ('in', 'not in'), ast.NotIn: ('not in', 'in')}
ARITHMETIC = {ast.Add: ('+', '-'), ast.Sub: ('-', '+'), ast.Mult: ('*', '/'),
              ast.Div: ('/', '*'), ast.FloorDiv: ('//', '*'), ast.Pow: ('**', '*')}
BOOLEAN = {ast.And: ('and', 'or'), ast.Or: ('or', 'and')}
#: Operator names, as the report shows them.
OPERATORS = ('comparison', 'arithmetic', 'augmented', 'boolean', 'not', 'negation', 'number',
             'bool', 'slice')


class _Offsets:
    """Byte offsets of (line, column) positions, as the ast module gives them."""

    def __init__(self, source: bytes) -> None:
        self.starts = [0]
        for line in source.splitlines(keepends=True):
            self.starts.append(self.starts[-1] + len(line))

    def __call__(self, line: int, column: int) -> int:
        return self.starts[line - 1] + column


def _skipped_nodes(tree: ast.AST) -> set[int]:
    """Return ids of nodes not to mutate: docstrings, annotations, f-strings, decorators."""
    skipped: set[int] = set()

    def skip(node: Optional[ast.AST]) -> None:
        if node is not None:
            skipped.update(id(child) for child in ast.walk(node))
    for node in ast.walk(tree):
        body = getattr(node, 'body', None)
        if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            skip(body[0])
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            skip(node.returns)
            for item in node.decorator_list:
                skip(item)
            for argument in (node.args.args + node.args.kwonlyargs + node.args.posonlyargs
                             + [node.args.vararg, node.args.kwarg]):
                if argument is not None:
                    skip(argument.annotation)
        elif isinstance(node, ast.ClassDef):
            for item in node.decorator_list:
                skip(item)
        elif isinstance(node, ast.AnnAssign):
            skip(node.annotation)
        elif isinstance(node, ast.JoinedStr):
            skip(node)
        elif isinstance(node, ast.Subscript) and _is_typing(node.value):
            skip(node)
        elif (isinstance(node, ast.If) and isinstance(node.test, ast.Name)
              and node.test.id == 'TYPE_CHECKING'):
            skip(node)
    return skipped


def _runtime_statements(tree: ast.Module) -> dict[int, int]:
    """Map ids of nodes that run inside function bodies to their statement's first line."""
    found: dict[int, int] = {}

    def mark(node: ast.AST, line: int) -> None:
        for inner in ast.walk(node):
            found[id(inner)] = line

    def block(statements: list, in_function: bool) -> None:
        for statement in statements:
            for name, value in ast.iter_fields(statement):
                items = value if isinstance(value, list) else [value]
                for item in items:
                    if isinstance(item, ast.stmt):
                        inner = in_function or (
                            name == 'body' and isinstance(
                                statement, (ast.FunctionDef, ast.AsyncFunctionDef)))
                        block([item], inner)
                    elif isinstance(item, (ast.ExceptHandler, ast.match_case)):
                        block(item.body, in_function)
                        if in_function:
                            for part in ast.iter_child_nodes(item):
                                if not isinstance(part, ast.stmt):
                                    mark(part, statement.lineno)
                    elif isinstance(item, ast.AST) and in_function:
                        mark(item, statement.lineno)

    block(tree.body, False)
    return found


def _is_typing(node: ast.AST) -> bool:
    names = ('Optional', 'Union', 'Sequence', 'Callable', 'NDArray', 'Literal', 'tuple',
             'list', 'dict', 'Iterable', 'Iterator', 'Mapping', 'type', 'set', 'Any')
    return (isinstance(node, ast.Name) and node.id in names) or (
        isinstance(node, ast.Attribute) and node.attr in names)


def _token_in_gap(source: bytes, start: int, end: int, token: str) -> Optional[tuple]:
    """Find ``token`` between two operands (only parentheses and blanks around it)."""
    gap = source[start:end].decode()
    words = token.split()
    pattern = r'\s+'.join(re.escape(w) for w in words)
    if token[0].isalpha():
        pattern = rf'(?<![\w]){pattern}(?![\w])'
    else:
        pattern = rf'(?<![<>=!*/+\-]){pattern}(?![<>=*/])'
    matches = list(re.finditer(pattern, gap))
    if len(matches) != 1 or re.sub(pattern, '', gap).strip(' \t\n\\()') != '':
        return None
    match = matches[0]
    return (start + len(gap[:match.start()].encode()), start + len(gap[:match.end()].encode()))


def find_sites(path: str, source: bytes) -> list[Site]:
    """Return every mutation site of one module, in source order."""
    tree = ast.parse(source)
    skipped = _skipped_nodes(tree)
    offset = _Offsets(source)
    lines = source.decode().splitlines()
    sites = []

    statements = _runtime_statements(tree)

    def add(node: ast.AST, operator: str, start: int, end: int, replacement: str) -> None:
        original = source[start:end].decode()
        sites.append(Site(path, node.lineno, operator, start, end, original, replacement,
                          lines[node.lineno - 1].strip(), statements.get(id(node), 0)))

    def end_of(node: ast.AST) -> int:
        return offset(node.end_lineno, node.end_col_offset)

    def start_of(node: ast.AST) -> int:
        return offset(node.lineno, node.col_offset)

    def between(node: ast.AST, left: ast.AST, right: ast.AST, token: str, new: str,
                operator: str) -> None:
        found = _token_in_gap(source, end_of(left), start_of(right), token)
        if found:
            add(node, operator, found[0], found[1], new)

    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Compare):
            operands = [node.left] + node.comparators
            for op, left, right in zip(node.ops, operands, operands[1:]):
                token, new = COMPARISONS[type(op)]
                between(node, left, right, token, new, 'comparison')
        elif isinstance(node, ast.BinOp) and type(node.op) in ARITHMETIC:
            if any(isinstance(side, (ast.JoinedStr, ast.Constant))
                   and isinstance(getattr(side, 'value', None), (str, bytes))
                   or isinstance(side, ast.JoinedStr) for side in (node.left, node.right)):
                continue
            token, new = ARITHMETIC[type(node.op)]
            between(node, node.left, node.right, token, new, 'arithmetic')
        elif isinstance(node, ast.AugAssign) and type(node.op) in ARITHMETIC:
            token, new = ARITHMETIC[type(node.op)]
            between(node, node.target, node.value, token + '=', new + '=', 'augmented')
        elif isinstance(node, ast.BoolOp):
            token, new = BOOLEAN[type(node.op)]
            for left, right in zip(node.values, node.values[1:]):
                between(node, left, right, token, new, 'boolean')
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.USub)):
            operand = node.operand
            start, inner = start_of(node), start_of(operand)
            kind = 'not' if isinstance(node.op, ast.Not) else 'negation'
            text = source[start:inner].decode()
            if text.strip() in ('not', '-'):
                add(node, kind, start, inner, '')
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float):
            value = node.value
            add(node, 'number', start_of(node), end_of(node), repr(value + 1))
        elif isinstance(node, ast.Constant) and isinstance(node.value, bool):
            add(node, 'bool', start_of(node), end_of(node), repr(not node.value))
        elif (isinstance(node, ast.Slice) and node.upper is not None
              and not isinstance(node.upper, ast.Constant)):
            upper = node.upper
            text = source[start_of(upper):end_of(upper)].decode()
            add(upper, 'slice', start_of(upper), end_of(upper), f'({text}) + 1')
    valid = []
    original = ast.dump(tree)
    for site in sorted(sites, key=lambda s: (s.start, s.end, s.replacement)):
        try:
            changed = ast.dump(ast.parse(apply(source, site)))
        except SyntaxError:
            continue
        if changed != original:
            valid.append(site)
    return valid


def apply(source: bytes, site: Site) -> bytes:
    """Return the source with the site's change made."""
    return source[:site.start] + site.replacement.encode() + source[site.end:]


def module_files(module: str, root: pathlib.Path = REPO) -> list[str]:
    """Return the .py files of a module entry (a file, a group or a package folder's files)."""
    if module in MODULE_GROUPS:
        return list(MODULE_GROUPS[module])
    path = root / module
    if path.is_file():
        return [module]
    return sorted(str(p.relative_to(root)) for p in path.glob('*.py')
                  if p.name not in SKIP_FILES)


def sample_sites(module: str, budget: int, seed: int, root: pathlib.Path = REPO) -> list[Site]:
    """Draw at most ``budget`` sites of a module, the same ones for the same source."""
    files = module_files(module, root)
    sizes = {f: len((root / f).read_bytes()) for f in files}
    total = sum(sizes.values()) or 1
    chosen = []
    for name in files:
        share = budget if len(files) == 1 else max(1, round(budget * sizes[name] / total))
        sites = find_sites(name, (root / name).read_bytes())
        chosen += sorted(draw(sites, share, random.Random(f'{name}:{seed}')),
                         key=lambda s: s.start)
    return chosen


def draw(sites: list[Site], count: int, rng: random.Random) -> list[Site]:
    """Draw ``count`` distinct sites; a smaller count draws the first ones of a larger."""
    pool, chosen = list(sites), []
    for taken in range(min(count, len(pool))):
        index = rng.randrange(len(pool) - taken)
        chosen.append(pool[index])
        pool[index] = pool[len(pool) - taken - 1]
    return chosen


# --- running --------------------------------------------------------------------------------

def make_snapshot(destination: pathlib.Path, root: pathlib.Path = REPO,
                  items: tuple[str, ...] = SNAPSHOT_ITEMS) -> pathlib.Path:
    """Copy the work tree (numba's cache included, bytecode left out) to ``destination``."""
    if destination.exists():
        shutil.rmtree(destination)
    destination.mkdir(parents=True)
    for item in items:
        source = root / item
        if source.is_dir():
            shutil.copytree(source, destination / item,
                            ignore=shutil.ignore_patterns('*.pyc', '.hypothesis'))
        elif source.is_file():
            shutil.copy2(source, destination / item)
    return destination


def test_environment(snapshot: pathlib.Path, jit: bool = True) -> dict[str, str]:
    """Return the environment of a test run in the snapshot (its modules imported first)."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(snapshot), str(snapshot / 'test')] + env.get('PYTHONPATH', '').split(os.pathsep))
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    env.setdefault('HYPOTHESIS_PROFILE', 'repeatable')
    env.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('OMP_NUM_THREADS', '1')
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    if not jit:
        env['NUMBA_DISABLE_JIT'] = '1'
    return env


def pytest_command(arguments: list[str]) -> list[str]:
    return [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
            '-o', 'addopts=', *arguments]


def baseline(snapshot: pathlib.Path, test_files: list[str], out: pathlib.Path,
             packages: tuple[str, ...] = ('grasp_planner', 'msg_adapters')) -> dict:
    """
    Run the test files once under coverage; return line -> tests, durations and failures.

    Returns a dict: ``lines`` {path: {line: [test ids]}}, ``durations`` {test id: s},
    ``failed`` [test ids], ``tests`` {file: [test ids]}.
    """
    out.mkdir(parents=True, exist_ok=True)
    data_file, junit = out / 'baseline.coverage', out / 'baseline.xml'
    for stale in (data_file, junit):
        stale.unlink(missing_ok=True)
    env = test_environment(snapshot)
    env['COVERAGE_FILE'] = str(data_file)
    subprocess.run(pytest_command([
        *(f'--cov={package}' for package in packages), '--cov-context=test',
        '--cov-report=', f'--junitxml={junit}', *test_files]), cwd=snapshot, env=env,
        check=False)
    return parse_baseline(snapshot, out)


def parse_baseline(snapshot: pathlib.Path, out: pathlib.Path) -> dict:
    """Read the coverage data and junit file of a baseline run in ``out``."""
    data_file, junit = out / 'baseline.coverage', out / 'baseline.xml'
    import coverage
    data = coverage.CoverageData(basename=str(data_file))
    data.read()
    lines: dict[str, dict[int, list[str]]] = {}
    for measured in data.measured_files():
        relative = str(pathlib.Path(measured).resolve().relative_to(snapshot.resolve()))
        by_line = data.contexts_by_lineno(measured)
        lines[relative] = {str(line): sorted({c.rsplit('|', 1)[0] for c in contexts if c})
                           for line, contexts in by_line.items()}
    durations, failed, tests = {}, [], {}
    for case in ElementTree.parse(junit).getroot().iter('testcase'):
        test_id = _test_id(case)
        durations[test_id] = float(case.get('time', 0.0))
        tests.setdefault(test_id.split('::')[0], []).append(test_id)
        if case.find('failure') is not None or case.find('error') is not None:
            failed.append(test_id)
    return {'lines': lines, 'durations': durations, 'failed': failed, 'tests': tests}


def refresh_tests(snapshot: pathlib.Path, files: list[str]) -> list[str]:
    """Copy the work tree's test/ into the snapshot; return the mapped files that changed."""
    changed = [f for f in files if not (snapshot / f).exists()
               or (snapshot / f).read_bytes() != (REPO / f).read_bytes()]
    for path in (REPO / 'test').rglob('*'):
        if path.is_file() and '__pycache__' not in path.parts and path.suffix != '.pyc':
            relative = str(path.relative_to(REPO))
            if path.name.startswith('test_') and path.suffix == '.py' and relative not in files:
                # Left as it was: a later run that maps it sees it changed and runs it under
                # coverage again (copied now, its baseline would silently be the old file's).
                continue
            target = snapshot / path.relative_to(REPO)
            target.parent.mkdir(parents=True, exist_ok=True)
            if not target.exists() or target.read_bytes() != path.read_bytes():
                shutil.copy2(path, target)
    return changed


def merge_baseline(base: dict, fresh: dict, files: list[str]) -> None:
    """Replace what ``base`` knows of the tests of ``files`` by ``fresh``."""
    def kept(test_id: str) -> bool:
        return test_id.split('::')[0] not in files
    for path, by_line in base['lines'].items():
        for line in by_line:
            by_line[line] = [t for t in by_line[line] if kept(t)]
    for path, by_line in fresh['lines'].items():
        target = base['lines'].setdefault(path, {})
        for line, tests in by_line.items():
            target[line] = sorted(set(target.get(line, [])) | set(tests))
    base['durations'] = {t: d for t, d in base['durations'].items() if kept(t)}
    base['durations'].update(fresh['durations'])
    base['failed'] = [t for t in base['failed'] if kept(t)] + fresh['failed']
    for name in files:
        base['tests'].pop(name, None)
    base['tests'].update(fresh['tests'])


def _test_id(case: ElementTree.Element) -> str:
    """Return the pytest node id of a junit testcase (classname is the dotted file path)."""
    classname = case.get('classname', '')
    parts = classname.split('.')
    # test.test_x.Class -> test/test_x.py::Class
    for cut in range(len(parts), 0, -1):
        candidate = '/'.join(parts[:cut]) + '.py'
        if candidate.startswith('test/'):
            rest = parts[cut:]
            return '::'.join([candidate, *rest, case.get('name', '')])
    return f'{classname}::{case.get("name", "")}'


@dataclass
class Outcome:
    """What happened to one mutant."""

    key: str
    path: str
    line: int
    operator: str
    original: str
    replacement: str
    code: str
    status: str  # killed | survived | timeout | not covered | error
    tests: int
    seconds: float
    detail: str = ''


def selected_tests(site: Site, test_files: tuple[str, ...], base: dict,
                   jit: bool = False) -> list[str]:
    """Return the tests of ``test_files`` that execute the site's line, baseline-green."""
    files = set(test_files)
    lines = base['lines'].get(site.path, {})
    if jit:
        chosen = [t for f in test_files for t in base['tests'].get(f, [])]
    elif site.statement == 0:
        chosen = [t for tests in lines.values() for t in tests]
    else:
        chosen = lines.get(str(site.statement), []) + lines.get(str(site.line), [])
    chosen = [t for t in chosen if t.split('::')[0] in files and t not in RECORD_TESTS]
    failed = set(base['failed'])
    # The tests written for planted bugs first: with -x a recheck stops at them soonest.
    return sorted({t for t in chosen if t not in failed},
                  key=lambda t: (t.split('::')[0] not in EXTRA_TESTS, t))


def run_mutant(site: Site, test_files: tuple[str, ...], snapshot: pathlib.Path, base: dict,
               digest: str = '', jit: bool = False) -> Outcome:
    """Plant the mutant in the snapshot, run its tests, restore the module."""
    tests = selected_tests(site, test_files, base, jit)
    outcome = Outcome(digest, site.path, site.line, site.operator, site.original,
                      site.replacement, site.code, 'not covered', len(tests), 0.0)
    if not tests:
        return outcome
    target = snapshot / site.path
    original = target.read_bytes()
    budget = 60.0 + 3.0 * sum(base['durations'].get(t, 1.0) for t in tests)
    run_limit = budget + 30.0
    if jit:
        # The kernel as plain Python is slower, by a factor the compiled baseline does not
        # show: each test gets five times the budget, the whole run three times that (a
        # surviving kernel mutant took 462 s of a 479 s limit on a loaded machine).
        budget = max(300.0, 5.0 * budget)
        run_limit = 3.0 * budget
    start = time.monotonic()
    try:
        target.write_bytes(apply(original, site))
        result = subprocess.run(pytest_command(['-x', '--timeout', str(int(budget)), *tests]),
                                cwd=snapshot, env=test_environment(
                                    snapshot, jit=not jit),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                timeout=run_limit, check=False)
        # 1: a test failed; 2-4: collection failed (the mutant breaks the import); 5: no
        # test ran, a fault of the runner's selection.
        outcome.status = {0: 'survived', 5: 'error'}.get(result.returncode, 'killed')
        tail = result.stdout.decode(errors='replace').strip().splitlines()
        outcome.detail = next((line for line in tail if line.startswith(('FAILED', 'ERROR'))),
                              tail[-1] if tail else '')[:200]
    except subprocess.TimeoutExpired:
        outcome.status = 'timeout'
    finally:
        target.write_bytes(original)
    outcome.seconds = round(time.monotonic() - start, 2)
    return outcome


def digest_of(site: Site, source: bytes) -> str:
    return hashlib.sha256(site.path.encode() + b'\0' + apply(source, site)).hexdigest()[:16]


# --- report ---------------------------------------------------------------------------------

def load_notes(path: pathlib.Path = NOTES) -> dict[str, dict]:
    """Return the explanations of survivors, keyed by ``Site.key``."""
    if not path.exists():
        return {}
    return {entry['key']: entry for entry in tomllib.loads(path.read_text())['survivor']}


def report(outcomes: list[Outcome], notes: dict[str, dict], command: str) -> str:
    """Return the report's markdown: score per module, then every survivor explained."""
    rows = ['| module | mutants | killed | survived | of which equivalent | score | score '
            'without equivalent |', '|---|---:|---:|---:|---:|---:|---:|']
    per_module: dict[str, list[Outcome]] = {}
    for outcome in outcomes:
        module = next(m for m in MODULES if outcome.path in module_files(m))
        per_module.setdefault(module, []).append(outcome)

    def row(name: str, items: list[Outcome]) -> str:
        killed = sum(o.status in ('killed', 'timeout') for o in items)
        equivalent = sum(o.status not in ('killed', 'timeout') and notes.get(
            site_key(o), {}).get('verdict') == 'equivalent' for o in items)
        total = max(len(items), 1)
        return (f'| {name} | {len(items)} | {killed} | {len(items) - killed} | {equivalent} | '
                f'{100.0 * killed / total:.1f}% | '
                f'{100.0 * killed / max(len(items) - equivalent, 1):.1f}% |')
    for module, items in per_module.items():
        rows.append(row(module, items))
    rows.append(row('**all**', outcomes))
    survivors = [o for o in outcomes if o.status not in ('killed', 'timeout')]
    lines = [REPORT_START, '', f'Generated by `{command}`.', '', *rows, '']
    if survivors:
        lines += ['Survivors, each with its verdict (`tools/mutation_survivors.toml`):', '',
                  '| where | change | status | verdict | why |', '|---|---|---|---|---|']
        for o in sorted(survivors, key=lambda o: (o.path, o.line)):
            note = notes.get(site_key(o), {})
            verdict = note.get('verdict', '**unexplained**')
            why = note.get('why', '').replace('|', '\\|')
            change = f'`{o.original}` -> `{o.replacement}`'.replace('|', '\\|')
            lines.append(f'| {o.path}:{o.line} | {change} in `{o.code}` | {o.status} | '
                         f'{verdict} | {why} |'.replace('`` ', '` ` '))
        lines.append('')
    lines.append(REPORT_END)
    return '\n'.join(lines)


def site_key(outcome: Outcome) -> str:
    return f'{outcome.path}|{outcome.code}|{outcome.original} -> {outcome.replacement}'


def write_report(text: str, page: pathlib.Path) -> None:
    """Replace the report between the markers of ``page`` (appended when missing)."""
    current = page.read_text() if page.exists() else '# Testing\n'
    if REPORT_START in current and REPORT_END in current:
        head, rest = current.split(REPORT_START, 1)
        tail = rest.split(REPORT_END, 1)[1]
        current = head + text + tail
    else:
        current = current.rstrip('\n') + '\n\n' + text + '\n'
    page.write_text(current)


# --- command line ---------------------------------------------------------------------------

def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--modules', nargs='*', default=list(MODULES),
                        help='module entries of MODULES (default: all)')
    parser.add_argument('--budget', type=int, default=None,
                        help='mutants per module (default: BUDGETS, else 30)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the site sampling')
    parser.add_argument('--out', default=str(REPO / 'out' / 'mutation'),
                        help='results and the snapshot go here')
    parser.add_argument('--recheck', action='store_true',
                        help='run the recorded survivors again (after new tests)')
    parser.add_argument('--unexplained', action='store_true',
                        help='with --recheck: only the survivors without a verdict')
    parser.add_argument('--report-only', action='store_true',
                        help='write the report from the recorded results, run nothing')
    parser.add_argument('--page', default=str(REPO / 'docs' / 'testing.md'))
    parser.add_argument('--list', action='store_true', help='print the sampled mutants only')
    parser.add_argument('--reuse-baseline', action='store_true',
                        help='keep the snapshot and baseline of the last run; copy the test '
                        'files anew and run only the changed ones (by content) under coverage')
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plan = []
    for module in args.modules:
        budget = args.budget or BUDGETS.get(module, DEFAULT_BUDGET)
        for site in sample_sites(module, budget, args.seed):
            plan.append((module, site, digest_of(site, (REPO / site.path).read_bytes())))
    if args.list:
        for module, site, digest in plan:
            print(f'{digest} {site.path}:{site.line} {site.operator}: '
                  f'{site.original!r} -> {site.replacement!r}   {site.code}')
        return 0
    results_file = out / 'results.json'
    results = json.loads(results_file.read_text()) if results_file.exists() else {}
    notes = load_notes()

    def again(digest: str) -> bool:
        outcome = Outcome(**results[digest])
        return args.recheck and outcome.status not in ('killed', 'timeout') and not (
            args.unexplained and site_key(outcome) in notes)
    todo = [(m, s, d) for m, s, d in plan if d not in results or again(d)]
    # ROS node tests last but the slow plain-Python kernels, so that a partial run has most.
    todo.sort(key=lambda item: (item[1].path in JIT_MODULES, item[0] in ROS_MODULES))
    if todo and not args.report_only:
        files = sorted(f for f in {f for m, _, _ in todo for f in MODULES[m]} | set(EXTRA_TESTS)
                       if (REPO / f).exists())
        stored = out / 'baseline.json'
        if args.reuse_baseline and (stored.exists() or (out / 'baseline.xml').exists()):
            snapshot = out / 'snapshot'
            base = json.loads(stored.read_text()) if stored.exists() else parse_baseline(
                snapshot, out)
            changed = refresh_tests(snapshot, files)
            print(f'baseline kept; {len(changed)} changed test files under coverage ...',
                  flush=True)
            if changed:
                merge_baseline(base, baseline(snapshot, changed, out / 'refresh'), changed)
        else:
            snapshot = make_snapshot(out / 'snapshot')
            print(f'baseline of {len(files)} test files under coverage ...', flush=True)
            base = baseline(snapshot, files, out)
        stored.write_text(json.dumps(base))
        if base['failed']:
            print(f'warning: failing before any mutation (left out): {base["failed"]}')
        for number, (module, site, digest) in enumerate(todo, 1):
            outcome = run_mutant(site, MODULES[module] + EXTRA_TESTS, snapshot, base, digest,
                                 site.path in JIT_MODULES)
            results[digest] = asdict(outcome)
            results_file.write_text(json.dumps(results, indent=1, sort_keys=True))
            print(f'[{number}/{len(todo)}] {outcome.status:11s} {outcome.seconds:6.1f} s '
                  f'{site.path}:{site.line} {site.original!r} -> {site.replacement!r} '
                  f'({outcome.tests} tests) {outcome.detail}', flush=True)
    outcomes = [Outcome(**results[d]) for _, _, d in plan if d in results]
    command = 'make mutate' + ('' if args.modules == list(MODULES) else
                               f' MUTATE_ARGS="--modules {" ".join(args.modules)}"')
    text = report(outcomes, load_notes(), command)
    write_report(text, pathlib.Path(args.page))
    print(text)
    killed = sum(o.status in ('killed', 'timeout') for o in outcomes)
    unexplained = [o for o in outcomes if o.status not in ('killed', 'timeout')
                   and site_key(o) not in load_notes()]
    print(f'\n{killed} of {len(outcomes)} mutants killed; {len(unexplained)} survivors '
          'without an explanation')
    return 1 if unexplained else 0


if __name__ == '__main__':
    sys.exit(main())
