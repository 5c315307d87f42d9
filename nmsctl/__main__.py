"""``python -m nmsctl``: the same as the ``nmsctl`` command."""
from nmsctl.cli.main import cli

if __name__ == "__main__":
    cli(prog_name="nmsctl")
