"""
Heap policy for ``solve_batch``: keep freed memory for the next chunk (glibc only).

A batch chunk allocates and frees some 20 MB of (N,) temporaries. With glibc's
default trim threshold (128 KiB) each arena gives that memory back to the
kernel when a chunk ends and faults it in again on the next one: about 30,000
page faults per 100,000 states, some 20 % of ``solve_batch``'s time on a VM.
``keep_freed_heap`` raises M_TRIM_THRESHOLD once, so that up to
``TRIM_THRESHOLD_BYTES`` of free heap stay mapped per arena.

Process-wide and done at most once. Left alone when the user chose a policy
(``MALLOC_TRIM_THRESHOLD_`` or ``MALLOC_TOP_PAD_`` in the environment) or
when the C library is not glibc.
"""

import ctypes
import functools
import os
import platform

#: Free heap [bytes] an arena keeps before returning memory to the kernel.
TRIM_THRESHOLD_BYTES = 64 << 20
_M_TRIM_THRESHOLD = -1        # glibc <malloc.h>
_USER_SETTINGS = ('MALLOC_TRIM_THRESHOLD_', 'MALLOC_TOP_PAD_')


@functools.cache
def keep_freed_heap():
    """Apply the policy once; return whether it is in force (False: left alone)."""
    if any(name in os.environ for name in _USER_SETTINGS):
        return False
    if platform.system() != 'Linux' or platform.libc_ver()[0] != 'glibc':
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
