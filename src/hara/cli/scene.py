"""`hara scene`: check and print scene files."""

from __future__ import annotations

from pathlib import Path

import click

from hara.cli.app import app


@app.group()
def scene() -> None:
    """Check scene files and print the default (thesis) scene."""


@scene.command("check")
@click.argument("scene_file", type=click.Path(path_type=Path))
def scene_check(scene_file: Path) -> None:
    """Validate SCENE_FILE and list its objects."""
    from hara.scene import load_scene

    loaded = load_scene(scene_file)
    click.echo(f"{scene_file}: scene {loaded.name!r} with {len(loaded.objects)} objects")
    for obj in loaded.objects:
        size = " x ".join(f"{100 * s:g}" for s in obj.size)
        click.echo(f"  {obj.body_id:>4}  {obj.name:<14} {obj.shape:<8} {size:<18} cm  {', '.join(obj.properties)}")


@scene.command("default")
def scene_default() -> None:
    """Print the thesis scene as YAML (a starting point for your own scene file)."""
    from hara.scene import default_scene

    click.echo(default_scene().to_yaml(), nl=False)
