"""
Print exact pins of the running environment, for requirements/lock.txt.

Like ``pip freeze --all --exclude-editable``, with two differences that make the lock
installable with ``pip install -r``:

- metadata directories that no installer wrote are left out: the ROS 2 wheels carry the
  ``*.egg-info`` of the colcon packages they were built from (``rclpy``, ``std_msgs``, ...),
  names that are not distributions on PyPI;
- pip itself and the project are left out; setuptools stays (the editable install and colcon
  build with it, and Python 3.12+ venvs no longer ship it).

Run it with the interpreter of a fresh venv that has requirements/base.in installed; the
Makefile target ``lock`` does all of that.
"""

import importlib.metadata
import platform
import re
import sys

SKIPPED = {'pip', 'grasp-planner'}

HEADER = """\
# Exact pins of every package `make venv` installs (runtime, ROS 2 wheels, tests, lint, colcon),
# resolved from requirements/base.in on {platform} with CPython {python}.
#
# Do not edit by hand. Regenerate after editing requirements/base.in with
#     make lock
# which creates a throwaway venv, runs `pip install -r requirements/base.in` in it and writes
# the output of `python requirements/freeze.py` here: `pip freeze --all --exclude-editable`
# less pip, the project itself, and the metadata of the colcon packages that the ROS 2 wheels
# carry inside them (`rclpy`, `std_msgs`, ...: no PyPI names).
"""


def canonical(name):
    """Return the normalized form of a distribution name (PEP 503)."""
    return re.sub(r'[-_.]+', '-', name).lower()


def main():
    """Write one ``name==version`` line per installed distribution to stdout."""
    pins = {}
    for dist in importlib.metadata.distributions():
        name = dist.metadata['Name']
        if not name or canonical(name) in SKIPPED:
            continue
        if dist.read_text('INSTALLER') is None:
            continue
        direct_url = dist.read_text('direct_url.json') or ''
        if '"editable": true' in direct_url or '"editable":true' in direct_url:
            continue
        pins[canonical(name)] = f'{name}=={dist.version}'
    sys.stdout.write(HEADER.format(
        platform=f'{platform.system()} {platform.machine()}',
        python=platform.python_version()))
    for key in sorted(pins):
        sys.stdout.write(pins[key] + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
