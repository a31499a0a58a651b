"""The batch heap policy: applied once on glibc, left alone when the user chose one."""

import platform
import subprocess
import sys

import pytest

_PROBE = ('from upspru_dynamics.core import allocator as a; '
          'print(a.keep_freed_heap(), a.keep_freed_heap())')


def _probe(**env):
    base = {'PATH': '/usr/bin:/bin', 'PYTHONPATH': ':'.join(sys.path)}
    done = subprocess.run([sys.executable, '-c', _PROBE], env={**base, **env},
                          capture_output=True, text=True, timeout=60, check=True)
    return done.stdout.split()


@pytest.mark.skipif(platform.libc_ver()[0] != 'glibc', reason='the policy is glibc only')
def test_applied_once_on_glibc():
    assert _probe() == ['True', 'True']


@pytest.mark.parametrize('name', ['MALLOC_TRIM_THRESHOLD_', 'MALLOC_TOP_PAD_'])
def test_left_alone_when_the_user_set_a_policy(name):
    assert _probe(**{name: '131072'}) == ['False', 'False']
