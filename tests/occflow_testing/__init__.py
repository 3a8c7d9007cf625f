"""Helpers the tests share, importable as `occflow_testing.<module>` (pytest puts tests/ on sys.path: pyproject's
[tool.pytest.ini_options] pythonpath). Builders of scenes and samples, small datasets, the metric test scenes."""
