"""``python -m nmsctl``: the command-line interface (used by batch and SLURM job scripts)."""
from nmsctl.cli.main import cli

if __name__ == "__main__":
    cli(prog_name="nmsctl")
