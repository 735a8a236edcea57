"""liverfx: needle insertion into liver tissue with FEniCSx (dolfinx).

Units throughout: mm, N, MPa (N/mm^2), s; names that cross a module boundary say their unit
(``force_N``, ``depth_mm``, ``C10_Pa``). Parameters given in Pa are converted to MPa inside the laws.
"""

__version__ = "0.1.0"


def __getattr__(name):
    # ``liverfx.prepare`` without importing dolfinx on ``import liverfx`` (the CLI's --help stays fast)
    if name == "prepare":
        from liverfx.model import prepare

        return prepare
    raise AttributeError(f"module 'liverfx' has no attribute {name!r}")
