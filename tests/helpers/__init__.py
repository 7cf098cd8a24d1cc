"""What the tests share: paths, a low-level FMU harness (fmpy), independent reference models.

Importable from every test folder as ``helpers`` (``pythonpath = ["tests"]`` in the pytest
options of ``pyproject.toml``); the fixtures that build FMUs are in ``tests/conftest.py``.
"""
