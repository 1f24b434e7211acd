"""The ``snappose3d`` command line."""
from __future__ import annotations

import sys
from pathlib import Path

import click


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="snappose3d")
def main() -> None:
    """snappose3d: single-frame 3D human pose estimation by diffusion (SnapPose3D)."""


@main.command()
@click.option("--config", "config_name", required=True, help="Shipped config name (paper, cpu, cpu_twin) or a TOML file.")
@click.option("--data", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="The Human3.6M folder (mocap_expmap/, cameras.pkl, metadata.xml, expmap_skeleton.json).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Run folder.")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its state.pt.")
@click.option("--cache-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Where the placed mocap is cached (default $SNAPPOSE3D_CACHE or ~/.cache/snappose3d).")
@click.option("--max-steps", type=int, default=None, help="Stop after this many optimiser steps (smoke runs).")
def train(config_name: str, data: Path, out: Path, resume: bool, cache_dir: Path | None, max_steps: int | None) -> None:
    """Train a lifter on the placed Human3.6M mocap (train subjects S1, S5, S6, S7, S8)."""
    from .models.config import load_config
    from .training.trainer import train as run

    try:
        cfg = load_config(config_name)
        run(cfg, data, out, resume=resume, cache_dir=cache_dir, max_steps=max_steps)
    except (FileNotFoundError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
