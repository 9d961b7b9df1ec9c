"""PLIM host tools: print tape, render synthetic views, verify, talk Modbus."""

#: The one version of the host package: pyproject.toml reads it from here
#: (``[tool.setuptools.dynamic]``), ``plim --version`` prints it and every
#: tape manifest records it.
__version__ = "0.1.0"
