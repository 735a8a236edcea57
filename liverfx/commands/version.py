"""``liverfx version``."""

NAME = "version"
HELP = "print the liverfx and dolfinx versions"
EXAMPLE = "liverfx version"


def add_arguments(parser) -> None:
    pass


def handle(args) -> int:
    import liverfx
    from liverfx import _compat

    print(f"liverfx {liverfx.__version__}, dolfinx {_compat.DOLFINX_VERSION}")
    return 0
