"""
All-or-nothing output directory: files are written to a staging directory, then moved in.

``with staged_directory(DIR) as stage: ... write files in stage ...``: the
staging directory is hidden inside DIR when DIR exists, else a hidden
sibling of it (same file system either way); on success each file is
renamed into DIR (created if needed, other files in it left alone; a directory as a
whole); on any
error the staging directory is removed and DIR is as it was, so no partial
output is ever left in DIR.
"""

import contextlib
import os
from pathlib import Path
import shutil
import tempfile


@contextlib.contextmanager
def staged_directory(directory):
    """Yield a staging ``Path``; its files land in ``directory`` only if the block succeeds."""
    target = Path(directory)
    if target.exists() and not target.is_dir():
        raise ValueError(f'{target}: exists and is not a directory')
    try:
        if target.is_dir():
            stage = Path(tempfile.mkdtemp(prefix='.', suffix='.staging', dir=target))
        else:
            parent = target.resolve().parent
            parent.mkdir(parents=True, exist_ok=True)
            stage = Path(tempfile.mkdtemp(prefix=f'.{target.resolve().name}.',
                                          suffix='.staging', dir=parent))
    except OSError as exc:                      # name the directory asked for
        raise OSError(exc.errno, f'cannot write: {exc.strerror}', str(target)) from None
    try:
        yield stage
        target.mkdir(exist_ok=True)
        mask = os.umask(0o022)
        os.umask(mask)
        for item in sorted(stage.iterdir()):
            os.chmod(item, (0o777 if item.is_dir() else 0o666) & ~mask)
            os.replace(item, target / item.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
