from . import _threads  # noqa: F401  (before numpy: see _threads)
