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
    import numpy as np

    from hara.scene import load_scene

    loaded = load_scene(scene_file)
    click.echo(f"{scene_file}: scene {loaded.name!r} with {len(loaded.objects)} objects")
    for obj in loaded.objects:
        size = " x ".join(f"{100 * s:g}" for s in obj.size)
        click.echo(f"  {obj.body_id:>4}  {obj.name:<14} {obj.shape:<8} {size:<18} cm  {', '.join(obj.properties)}")
        if obj.has_frame_offset:
            position = ", ".join(f"{100 * v + 0.0:.1f}" for v in obj.frame_offset[:3])
            turn = 2 * np.degrees(np.arccos(min(1.0, abs(obj.frame_offset[6]))))
            click.echo(f"        box frame offset: ({position}) cm, turned {turn:.0f} deg from the tracked frame")


@scene.command("default")
def scene_default() -> None:
    """Print the thesis scene as YAML (a starting point for your own scene file)."""
    from hara.scene import default_scene

    click.echo(default_scene().to_yaml(), nl=False)


@scene.command("fit")
@click.argument("session", type=click.Path(path_type=Path))
@click.option("--scene", "scene_file", type=click.Path(path_type=Path), default=None,
              help="The scene to fit (default: the session's own); its objects must be the session's.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="Where to write the fitted scene (YAML).")
@click.option("--snapshot", type=click.Path(path_type=Path), default=None,
              help="Also draw one still moment with the old and the fitted scene side by side (PNG).")
@click.option("--force", is_flag=True, help="Overwrite --out and --snapshot if they exist.")
def scene_fit(session: Path, scene_file: Path | None, out: Path, snapshot: Path | None, force: bool) -> None:
    """Propose each object's frame offset (tracked rigid-body frame -> box frame) from SESSION.

    From the frames where an object is tracked and still: its up axis (the local axis most
    aligned with world +z, turned onto local +z) and its centre (its box's lowest point on the
    top of the plane object it rests on). Re-import the raw data with the fitted scene
    (--scene) so that the recordings hold box-frame poses.
    """
    import dataclasses

    from hara.atomic_files import write_text_atomically
    from hara.cli.app import check_output_file
    from hara.errors import HaraInputError
    from hara.recording_file import read_recording
    from hara.scene import load_scene
    from hara.scene_fit import corrected_recording, fit_frame_offsets, fitted_scene, most_still_time

    check_output_file(out, force=force, option="--out")
    if snapshot is not None:
        from hara.viz.snapshot import check_snapshot_path

        check_snapshot_path(snapshot, force=force)
    recording = read_recording(session)
    if scene_file is not None:
        given = load_scene(scene_file)
        if given.object_names != recording.scene.object_names:
            raise HaraInputError(
                f"{scene_file}: its objects ({', '.join(given.object_names)}) are not those of {session} "
                f"({', '.join(recording.scene.object_names)}); give the scene the session was imported with."
            )
        recording = dataclasses.replace(recording, scene=given)
    proposals = fit_frame_offsets(recording)
    for proposal in proposals:
        click.echo(proposal.describe())
    fitted = fitted_scene(recording.scene, proposals)
    write_text_atomically(out, fitted.to_yaml())
    click.echo(f"wrote {out}: {sum(p.changed for p in proposals)} of {len(proposals)} objects changed; "
               f"re-import the raw data with --scene {out}.")
    if snapshot is not None:
        _before_after(snapshot, recording, corrected_recording(recording, proposals), most_still_time(recording))
        click.echo(f"wrote {snapshot}: before (left) and after (right)")


def _before_after(path: Path, before: object, after: object, time_s: float) -> None:
    """One PNG: the snapshot of ``before`` at ``time_s`` left, of ``after`` right."""
    import numpy as np
    from matplotlib.image import imsave

    from hara.recording import Recording
    from hara.viz.snapshot import render_snapshot

    images = []
    for recording, title in ((before, "before (old scene)"), (after, "after (fitted scene)")):
        assert isinstance(recording, Recording)
        figure = render_snapshot(recording, time_s, size_px=(800, 700), trail_s=0.0, title=title)
        figure.canvas.draw()
        images.append(np.asarray(figure.canvas.buffer_rgba()))  # type: ignore[attr-defined]
    imsave(path, np.concatenate(images, axis=1))
