"""Data package ``hneuro.urdf``: the leg template (leg.urdf) and the example subjects
(subjects/*.toml). No code.

This file exists because setuptools' editable install cannot import a namespace package mapped
with package-dir below a regular package (``hneuro.urdf`` would raise ModuleNotFoundError), and
importlib.resources needs the package importable. Look files up via :mod:`hneuro.io.bundled`.
"""
