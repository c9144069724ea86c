import common._threads  # noqa: F401  (before numpy: see common/_threads.py)
