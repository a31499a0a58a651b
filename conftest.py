"""Repository root: pytest puts it on sys.path, so tests import ``devkit`` and ``bench``."""
