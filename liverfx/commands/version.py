"""``liverfx version``."""

NAME = "version"
HELP = "print the versions of liverfx and of the libraries its answers depend on, and its git commit"
EXAMPLE = "liverfx version"


def add_arguments(parser) -> None:
    pass


def handle(args) -> int:
    from liverfx.provenance import git_commit, versions

    print(", ".join(f"{name} {version}" for name, version in versions().items()))
    commit = git_commit()
    print(f"git commit {commit}" if commit else "not run from a git checkout")
    return 0
