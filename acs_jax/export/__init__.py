"""Firmware export: frozen parameters → ``acs_params.h`` + the hand-written C99 filter
(``firmware_export/``), a host build and a ctypes binding for tests and ``firmware-run``.

The names below load on first use (PEP 562), so a JAX-free module of this package
(:mod:`~acs_jax.export.sources`, :mod:`~acs_jax.export.frozen`, :mod:`~acs_jax.export.header`,
:mod:`~acs_jax.export.host`) can be imported without importing JAX.
"""

import importlib

__all__ = ["export_firmware", "render_params_header", "hex_literal", "parse_hex_literal", "FIRMWARE_SRC", "C_SOURCES"]

_WHERE = {"export_firmware": "firmware", "render_params_header": "firmware", "hex_literal": "header",
          "parse_hex_literal": "header", "FIRMWARE_SRC": "sources", "C_SOURCES": "sources"}


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f"acs_jax.export.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'acs_jax.export' has no attribute {name!r}")
