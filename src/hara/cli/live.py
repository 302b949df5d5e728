"""`hara live` (recognition and anticipation on live streams, published on ZeroMQ) and `hara listen`."""

from __future__ import annotations

import json
import math
import resource
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from hara.cli.app import app
from hara.cli.capture import natnet_scene, parse_version, pupil_client, say, status_printer, stop_on_signals
from hara.errors import HaraInputError

if TYPE_CHECKING:
    from hara.live.loop import LiveLoop
    from hara.live.messages import StatusMessage
    from hara.models.base import Recognizer
    from hara.scene import Scene

#: Minutes of the simulated lab that `hara live --simulate` plays.
SIMULATED_MINUTES = 5.0


def _status_line(status: StatusMessage) -> str:
    parts = [f"{status.uptime_s:7.1f} s", f"{status.model}{' (fallback)' if status.fallback_active else ''}"]
    for name, stream in (("recognition", status.recognition), ("anticipation", status.anticipation)):
        if stream is not None:
            parts.append(f"{name} {stream.rate_hz:.1f} Hz, p99 {stream.latency_ms['p99']:.1f} ms, "
                         f"{stream.skipped} skipped")
    for name, source in (("mocap", status.mocap), ("gaze", status.gaze)):
        if source is not None:
            parts.append(f"{name} {source.rate_hz:.0f} Hz" if source.alive else f"{name.upper()} SILENT")
    return " | ".join(parts)


def _status_shower() -> Callable[[StatusMessage], None]:
    printer = status_printer()

    def show(status: StatusMessage) -> None:
        printer(_status_line(status))

    return show


def _load_models(model_files: tuple[Path, ...], fallback_file: Path | None) -> tuple[Any, Any, Any]:
    from hara.models import load_model

    if not 1 <= len(model_files) <= 2:
        raise HaraInputError(f"--model takes the recognizer and at most one anticipation scorer. Got "
                             f"{len(model_files)}: {', '.join(map(str, model_files))}.")
    models = [load_model(path) for path in model_files]
    fallback = load_model(fallback_file) if fallback_file is not None else None
    return models[0], models[-1], fallback


def _smoother(model: Recognizer | None, smooth: str) -> Any:
    from hara.recognition import smoother_for_model

    if model is None or smooth == "none":
        return None
    return smoother_for_model(model).online(score_kind=model.score_kind)


def _make_loop(recognizer: Recognizer, scorer: Recognizer, fallback: Recognizer | None, scene: Scene, *,
               publish: Callable[[Any], bool], smooth: str, rate_hz: float, anticipation_rate_hz: float,
               horizon_s: float, gaze_wait_s: float, gaze_timeout_s: float, expects_gaze: bool, catch_up: bool,
               clock: Callable[[], float], start_time_unix: float, view: dict[str, Any] | None = None,
               sampler_map: Any = None, anticipation_thread: bool = False) -> LiveLoop:
    from hara.anticipation import Anticipator
    from hara.live.loop import LiveLoop, check_model_fits

    for model in (recognizer, scorer, fallback):
        if model is not None:
            check_model_fits(model, scene)  # a scene from Motive may lack the objects the models know
    anticipator = Anticipator(scorer, horizon_s=horizon_s, sampler_map=sampler_map) if anticipation_rate_hz > 0 else None
    note = anticipator.label_samplers.never_anticipated(scorer.name) if anticipator is not None else None
    if note is not None:
        say(note)
    loop = LiveLoop(recognizer, scene, rate_hz=rate_hz, smoother=_smoother(recognizer, smooth),
                    anticipator=anticipator, anticipation_rate_hz=anticipation_rate_hz or 1.0, publish=publish,
                    fallback=fallback, fallback_smoother=_smoother(fallback, smooth), gaze_timeout_s=gaze_timeout_s,
                    gaze_wait_s=gaze_wait_s, expects_gaze=expects_gaze, catch_up=catch_up,
                    anticipate_in_thread=anticipation_thread and not catch_up, clock=clock,
                    start_time_unix=start_time_unix)
    seconds = loop.warm_up()
    if seconds >= 1.0:
        say(f"Compiled hara's kernels in {seconds:.1f} s (the first run on this machine; later runs load them from "
            "numba's cache)")
    if view is not None:
        from hara.live.publish import Fanout
        from hara.live.viewer import LiveViewer, open_viewer

        stream = open_viewer(save=view.get("save"), name=view["name"], start_time_unix=start_time_unix)
        loop.publish = Fanout(publish, LiveViewer(stream, loop.buffer, recognizer.vocabulary_,
                                                  wait_when_behind=catch_up))
        say(f"Rerun: saving to {view['save']}" if view.get("save") is not None else "Rerun: streaming to the viewer")
    return loop


def _close(loop: LiveLoop) -> None:
    """Stop the loop's anticipation thread, and log the last frames to Rerun (when it streams there)."""
    from hara.live.publish import Fanout

    loop.close()
    if isinstance(loop.publish, Fanout):
        loop.publish.close()


def _view_options(rerun: bool, save: Path | None, force: bool, name: str) -> dict[str, Any] | None:
    """What --rerun / --rerun-save ask for (checked before anything starts); None for neither."""
    from hara.viz.rerun_session import choose_view_target, display_available

    if rerun and save is not None:
        raise HaraInputError("--rerun streams to the viewer, --rerun-save to a file: give one of them.")
    if save is not None:
        choose_view_target(save, save, force=force)  # hara view's checks: .rrd, not there unless --force, its folder
        return {"save": save, "name": name}
    if rerun:
        if not display_available():
            raise HaraInputError("--rerun opens the Rerun viewer, and no display ($DISPLAY, $WAYLAND_DISPLAY) is set: "
                                 "save with --rerun-save FILE.rrd instead.")
        return {"save": None, "name": name}
    return None


def _peak_memory_mb() -> float:
    """This process's peak resident memory, MB: the kernel's high-water mark (ru_maxrss carries over a
    parent's across fork and exec, so /proc's is preferred where there is one)."""
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _write_stats(path: Path, loop: LiveLoop, final: StatusMessage, source: str,
                 recorded: dict[str, Any] | None) -> None:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    stats = {"source": source, "model": loop.model.name, **loop.summary(),
             "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": _peak_memory_mb(),
             "final_status": final.payload(), "record": recorded}
    path.write_text(json.dumps(_without_nan(stats), indent=2, allow_nan=False) + "\n", encoding="utf-8")


def _without_nan(value: Any) -> Any:
    """JSON-ready: NaN and infinities (no message yet, a silent source) as null."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _without_nan(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_without_nan(item) for item in value]
    return value


@app.command()
@click.option("--model", "model_files", required=True, multiple=True, type=click.Path(path_type=Path),
              help="The recognizer's model file; a second --model scores anticipation [default: the recognizer].")
@click.option("--replay", "replay_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Play a session file as if it were live.")
@click.option("--speed", type=click.FloatRange(min=0.0), default=1.0, show_default=True,
              help="--replay / --simulate: multiple of real time; 0: as fast as possible, every step computed.")
@click.option("--natnet", "natnet_host", default=None, help="Motive's address (or the stand-in's: 127.0.0.1).")
@click.option("--lsl", "lsl_names", multiple=True,
              help="Lab Streaming Layer streams instead of NatNet: the motion-capture stream's name, then (repeat "
                   "--lsl) the gaze stream's; needs --scene.")
@click.option("--pupil", "pupil_address", default=None,
              help="With --natnet: Pupil Capture's address, HOST or HOST:PORT (default port 50020).")
@click.option("--simulate", is_flag=True, help="Play the simulated lab (--minutes of it).")
@click.option("--minutes", type=click.FloatRange(min=0.2), default=SIMULATED_MINUTES, show_default=True,
              help="--simulate: minutes of the simulated lab.")
@click.option("--seed", type=int, default=0, show_default=True, help="--simulate: the simulation's seed.")
@click.option("--scene", "scene_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="--natnet: the scene YAML naming Motive's rigid bodies [default: from Motive's definitions].")
@click.option("--command-port", type=click.IntRange(1, 65535), default=1510, show_default=True)
@click.option("--data-port", type=click.IntRange(1, 65535), default=1511, show_default=True)
@click.option("--local", "local_ip", default="127.0.0.1", show_default=True,
              help="Address of this machine's interface towards Motive.")
@click.option("--natnet-version", "natnet_version", default="4.1", show_default=True)
@click.option("--connect-timeout", type=click.FloatRange(min=0.1), default=5.0, show_default=True,
              help="Seconds to wait for Motive's answer.")
@click.option("--min-confidence", type=click.FloatRange(0.0, 1.0), default=0.6, show_default=True,
              help="Gaze samples below this confidence are not used.")
@click.option("--publish", "address", default="tcp://127.0.0.1:5556", show_default=True,
              help="ZeroMQ address to publish on (tcp://HOST:PORT; 127.0.0.1 keeps it on this machine).")
@click.option("--json", "use_json", is_flag=True, help="Encode messages as JSON instead of msgpack.")
@click.option("--hwm", "high_water_mark", type=click.IntRange(min=1), default=100, show_default=True,
              help="Messages queued per subscriber before a slow one loses messages.")
@click.option("--wait-for-subscriber", "wait_s", type=click.FloatRange(min=0.0), default=0.0, show_default=True,
              help="Seconds to wait for a subscriber before starting (so that it gets the first messages).")
@click.option("--rate", "rate_hz", type=click.FloatRange(min=0.0, min_open=True, max=1000.0), default=10.0,
              show_default=True, help="Recognition steps per second.")
@click.option("--anticipation-rate", "anticipation_rate_hz", type=click.FloatRange(min=0.0, max=1000.0),
              default=10.0, show_default=True, help="Anticipation steps per second (0: none).")
@click.option("--horizon", "horizon_s", type=click.FloatRange(min=0.1, max=5.0), default=1.0, show_default=True,
              help="How far ahead to anticipate, seconds.")
@click.option("--smooth", type=click.Choice(["online", "none"]), default="online", show_default=True,
              help="Label by the HMM's forward filter (online) or by the arg-max of the scores (none).")
@click.option("--anticipation-thread", "anticipation_thread", is_flag=True,
              help="Anticipate on a thread of its own (for scorers slower than the recognition period, e.g. "
                   "lstm_structural or a thesis-size SVM); by default each anticipation step runs right after "
                   "the recognition step of its time, which is quicker with compiled scorers.")
@click.option("--gaze-wait", "gaze_wait_s", type=click.FloatRange(min=0.0), default=0.1, show_default=True,
              help="Seconds of motion capture a step waits for the gaze after it (late gaze; 0: no waiting).")
@click.option("--fallback-model", "fallback_file", type=click.Path(path_type=Path), default=None,
              help="A model without gaze inputs that recognizes while gaze is missing.")
@click.option("--gaze-timeout", "gaze_timeout_s", type=click.FloatRange(min=0.0, min_open=True), default=1.0,
              show_default=True, help="Seconds without gaze after which it counts as missing.")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds [default: the end of a replay, or Ctrl-C].")
@click.option("--rerun", "rerun", is_flag=True,
              help="Stream the scene and the predictions to the Rerun viewer (spawned, or one already running).")
@click.option("--rerun-save", "rerun_save", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Stream them into this Rerun file (.rrd) instead: no display needed.")
@click.option("--record", "record_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="--natnet / --lsl: also record the streams into this new session file while predicting.")
@click.option("--force", is_flag=True, help="Overwrite the --record and --rerun-save files if they exist.")
@click.option("--stats", "stats_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write counts, rates, skipped steps, latency percentiles, CPU and memory as JSON here at the end.")
@click.option("--sampler-map", "sampler_map_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A YAML file mapping the scorer's labels to the thesis's samplers (samplers: {approach: "
                   "reaching, ...}); without it the thesis's label names are used.")
@click.option("--quiet", is_flag=True, help="No status line.")
def live(model_files: tuple[Path, ...], replay_path: Path | None, speed: float, natnet_host: str | None,
         lsl_names: tuple[str, ...], pupil_address: str | None, simulate: bool, minutes: float, seed: int, scene_file: Path | None,
         command_port: int, data_port: int, local_ip: str, natnet_version: str, connect_timeout: float,
         min_confidence: float, address: str, use_json: bool, high_water_mark: int, wait_s: float, rate_hz: float,
         anticipation_rate_hz: float, horizon_s: float, anticipation_thread: bool, smooth: str, gaze_wait_s: float,
         fallback_file: Path | None,
         gaze_timeout_s: float, duration_s: float | None, rerun: bool, rerun_save: Path | None,
         record_path: Path | None, force: bool,
         stats_path: Path | None, sampler_map_path: Path | None, quiet: bool) -> None:
    """Recognize (and anticipate) the activity on live streams and publish it on ZeroMQ.

    Frames come from Motive (--natnet, with Pupil Capture's gaze: --pupil), Lab Streaming
    Layer streams (--lsl MOCAP [--lsl GAZE]), a session file (--replay) or the simulated lab
    (--simulate). Topics hara.recognition, hara.anticipation
    and hara.status, msgpack (or --json), schema in docs/live.md; `hara listen` prints them.
    """
    from hara.live.publish import Publisher, check_address

    if sum((replay_path is not None, natnet_host is not None, bool(lsl_names), simulate)) != 1:
        raise HaraInputError("Say where frames come from: --replay SESSION.h5, --natnet HOST, --lsl NAME or "
                             "--simulate (one of them).")
    if pupil_address is not None and natnet_host is None:
        raise HaraInputError("--pupil goes with --natnet (with --lsl, name the gaze stream with a second --lsl; a "
                             "replayed or simulated session brings its own gaze).")
    if lsl_names and scene_file is None:
        raise HaraInputError("Lab Streaming Layer streams carry no scene: give --scene SCENE.yaml with --lsl.")
    if len(lsl_names) > 2:
        raise HaraInputError(f"--lsl takes the motion-capture stream and at most one gaze stream. Got {len(lsl_names)}: "
                             f"{', '.join(lsl_names)}.")
    live_source = natnet_host is not None or bool(lsl_names)
    check_address(address)
    if stats_path is not None and not stats_path.parent.is_dir():
        raise HaraInputError(f"{stats_path}: the folder {stats_path.parent} does not exist.")
    if record_path is not None:
        _check_record_path(record_path, force=force, live_source=live_source)
    recognizer, scorer, fallback = _load_models(model_files, fallback_file)
    from hara.anticipation.labels import LabelSamplers, SamplerMap

    sampler_map = SamplerMap.read(sampler_map_path) if sampler_map_path is not None else None
    LabelSamplers.of(scorer.vocabulary_, sampler_map)  # a label the scorer lacks fails before any stream
    show = None if quiet else _status_shower()
    name = replay_path.stem if replay_path is not None else (f"live {natnet_host or lsl_names[0]}" if live_source
                                                              else "simulated")
    options = {"smooth": smooth, "rate_hz": rate_hz, "anticipation_rate_hz": anticipation_rate_hz,
               "horizon_s": horizon_s, "gaze_wait_s": gaze_wait_s, "gaze_timeout_s": gaze_timeout_s,
               "view": _view_options(rerun, rerun_save, force, name), "sampler_map": sampler_map,
               "anticipation_thread": anticipation_thread}
    if not live_source:
        from hara.live.loop import check_model_fits

        recording = _session(replay_path, minutes, seed)
        for model in (recognizer, scorer, fallback):
            if model is not None:
                check_model_fits(model, recording.scene)  # before binding the address
    from threadpoolctl import threadpool_limits

    # Recognition and anticipation run on threads of their own: one BLAS / OpenMP thread each (a
    # pool of several per step only waits for the cores the other thread is using).
    with Publisher(address, encoding="json" if use_json else "msgpack", high_water_mark=high_water_mark) as publisher, \
            stop_on_signals() as stop, threadpool_limits(1):
        say(f"publishing on {publisher.address} ({publisher.encoding})")
        if wait_s > 0 and not publisher.wait_for_subscriber(wait_s):
            say(f"no subscriber within {wait_s:g} s; starting anyway")
        if natnet_host is not None:
            loop, final, recorded = _run_natnet(natnet_host, recognizer, scorer, fallback, publisher, options, stop, show,
                                      scene_file=scene_file, command_port=command_port, data_port=data_port,
                                      local_ip=local_ip, natnet_version=natnet_version,
                                      connect_timeout=connect_timeout, pupil_address=pupil_address,
                                      min_confidence=min_confidence, duration_s=duration_s,
                                      record_path=record_path, force=force)
            source = f"natnet {natnet_host}"
        elif lsl_names:
            assert scene_file is not None
            loop, final, recorded = _run_lsl(lsl_names, scene_file, recognizer, scorer, fallback, publisher, options,
                                             stop, show, timeout_s=connect_timeout, duration_s=duration_s,
                                             record_path=record_path, force=force)
            source = f"lsl {', '.join(lsl_names)}"
        else:
            from hara.live.sources import replay

            loop = _make_loop(recognizer, scorer, fallback, recording.scene, publish=publisher,
                              expects_gaze=len(recording.gaze) > 0, catch_up=speed == 0, clock=time.monotonic,
                              start_time_unix=recording.start_time_unix, **options)  # type: ignore[arg-type]
            try:
                final = replay(loop, recording, speed=speed, duration_s=duration_s, stop=stop, on_status=show)
            finally:
                _close(loop)
            recorded = None
            source = f"replay {replay_path}" if replay_path is not None else f"simulate seed {seed}"
    if not quiet:
        click.echo("", err=True)
    summary = loop.summary()
    recognition = summary["recognition"]
    assert isinstance(recognition, dict)
    click.echo(f"published {recognition['published']} recognition, "
               f"{loop.anticipation.published} anticipation and {loop.status_published} status messages in "
               f"{final.uptime_s:.1f} s; {recognition['skipped']} recognition steps skipped; latency p50 "
               f"{recognition['latency_ms']['p50']:.1f} ms, p99 {recognition['latency_ms']['p99']:.1f} ms")
    if recorded is not None:
        click.echo(f"recorded {recorded['frames']} frames and {recorded['gaze_samples']} gaze samples into {record_path}")
    if stats_path is not None:
        _write_stats(stats_path, loop, final, source, recorded)


def _check_record_path(path: Path, *, force: bool, live_source: bool) -> None:
    if not live_source:
        raise HaraInputError("--record goes with --natnet or --lsl: a replayed or simulated session is a file already "
                             "(hara simulate writes one).")
    if path.exists() and not force:
        raise HaraInputError(f"{path}: already exists; pass --force to overwrite it.")
    if not path.parent.is_dir():
        raise HaraInputError(f"{path}: the folder {path.parent} does not exist.")


def _session(replay_path: Path | None, minutes: float, seed: int) -> Any:
    if replay_path is not None:
        from hara.recording_file import read_recording

        recording = read_recording(replay_path)
        if len(recording) < 2:
            raise HaraInputError(f"{replay_path}: the session has {len(recording)} frames; a replay needs at least 2.")
        return recording
    from hara.sim import simulate_session

    say(f"simulating {minutes:g} minutes of the lab (seed {seed})")
    return simulate_session(duration_s=minutes * 60.0, seed=seed)


def _run_natnet(host: str, recognizer: Recognizer, scorer: Recognizer, fallback: Recognizer | None, publisher: Any,
                options: dict[str, Any], stop: threading.Event, show: Any, *, scene_file: Path | None,
                command_port: int, data_port: int, local_ip: str, natnet_version: str, connect_timeout: float,
                pupil_address: str | None, min_confidence: float, duration_s: float | None,
                record_path: Path | None, force: bool) -> tuple[LiveLoop, StatusMessage, dict[str, Any] | None]:
    from hara.capture.natnet.client import NatNetClient
    from hara.capture.sources import NatNetMocap, PupilGaze
    from hara.live.sources import StampedClient
    from hara.scene import load_scene

    scene = load_scene(scene_file) if scene_file is not None else None
    client = NatNetClient(host, command_port=command_port, data_port=data_port, local_ip=local_ip,
                          version=parse_version(natnet_version), on_event=say)
    pupil = pupil_client(pupil_address, clock=client.clock, min_confidence=min_confidence)
    client.start()
    try:
        scene = natnet_scene(client, scene, host=host, command_port=command_port, local_ip=local_ip,
                             timeout_s=connect_timeout)
        gaze = None
        if pupil is not None:
            pupil.start()
            if not pupil.connected:
                say(f"no answer from Pupil Capture at {pupil_address}: recognizing without gaze until it answers")
            gaze = PupilGaze(pupil, scene)
        stamped = StampedClient(client)
        mocap = NatNetMocap(stamped.as_client(), scene)
        loop = _make_loop(recognizer, scorer, fallback, scene, publish=publisher, expects_gaze=pupil is not None,
                          catch_up=False, clock=client.clock, start_time_unix=time.time(), **options)
        metadata = {"natnet_server": f"{host}:{command_port}", "recorded_by": "hara live"}
        if pupil_address is not None:
            metadata["pupil_capture"] = pupil_address
        final, recorded = _run_live_sources(loop, mocap, gaze, stop, show, clock=client.clock, duration_s=duration_s,
                                            arrivals=lambda: stamped.arrivals, record_path=record_path, force=force,
                                            source="natnet", metadata=metadata)
        return loop, final, recorded
    finally:
        client.stop()
        if pupil is not None:
            pupil.stop()


def _run_lsl(names: tuple[str, ...], scene_file: Path, recognizer: Recognizer, scorer: Recognizer,
             fallback: Recognizer | None, publisher: Any, options: dict[str, Any], stop: threading.Event, show: Any, *,
             timeout_s: float, duration_s: float | None, record_path: Path | None,
             force: bool) -> tuple[LiveLoop, StatusMessage, dict[str, Any] | None]:
    from hara.capture.lsl import LslGazeSource, LslMocapSource
    from hara.scene import load_scene

    scene = load_scene(scene_file)
    clock = time.monotonic
    mocap = LslMocapSource(names[0], scene, clock=clock, timeout_s=timeout_s)
    gaze = None
    try:
        gaze = LslGazeSource(names[1], clock=clock, timeout_s=timeout_s, scene=scene) if len(names) > 1 else None
        if mocap.channels.missing:
            say(f"the stream {names[0]!r} carries no channels for {', '.join(mocap.channels.missing)}: untracked")
        loop = _make_loop(recognizer, scorer, fallback, scene, publish=publisher, expects_gaze=gaze is not None,
                          catch_up=False, clock=clock, start_time_unix=time.time(), **options)
        final, recorded = _run_live_sources(loop, mocap, gaze, stop, show, clock=clock, duration_s=duration_s,
                                            arrivals=None, record_path=record_path, force=force, source="lsl",
                                            metadata={"lsl_streams": ", ".join(names), "recorded_by": "hara live"})
        return loop, final, recorded
    finally:
        mocap.close()
        if gaze is not None:
            gaze.close()


def _run_live_sources(loop: LiveLoop, mocap: Any, gaze: Any, stop: threading.Event, show: Any, *,
                      clock: Callable[[], float], duration_s: float | None, arrivals: Any, record_path: Path | None,
                      force: bool, source: str,
                      metadata: dict[str, str]) -> tuple[StatusMessage, dict[str, Any] | None]:
    """Poll the sources into the loop (recording them too with ``record_path``); the final status and what was recorded."""
    from contextlib import nullcontext

    from hara.live.sources import run_sources
    from hara.recording_file import RecordingWriter

    writer: Any = nullcontext() if record_path is None else RecordingWriter(
        record_path, loop.buffer.scene, source=source, metadata=metadata, force=force, device_clocks=True)
    try:
        with writer:
            final = run_sources(loop, mocap, gaze, start_s=clock(), duration_s=duration_s, stop=stop, on_status=show,
                                arrivals=arrivals, record=None if record_path is None else writer)
    finally:
        _close(loop)
    if record_path is None:
        return final, None
    return final, {"path": str(record_path), "frames": writer.frames_written, "gaze_samples": writer.gaze_written}


@app.command()
@click.argument("address", default="tcp://127.0.0.1:5556")
@click.option("--topic", "topics", multiple=True,
              help="A topic (prefix) to print: hara.recognition, hara.anticipation, hara.status; repeatable "
                   "[default: all].")
@click.option("--count", type=click.IntRange(min=1), default=None, help="Stop after this many messages.")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds [default: until Ctrl-C].")
def listen(address: str, topics: tuple[str, ...], count: int | None, duration_s: float | None) -> None:
    """Print what `hara live` publishes at ADDRESS, one message a line: the topic, then the message as JSON."""
    from hara.live.publish import Subscriber

    started = time.monotonic()
    received = 0
    with Subscriber(address, topics=topics or ("hara.",)) as subscriber, stop_on_signals() as stop:
        while not stop.is_set() and (count is None or received < count):
            left = None if duration_s is None else duration_s - (time.monotonic() - started)
            if left is not None and left <= 0:
                break
            message = subscriber.receive(0.2 if left is None else min(0.2, left))
            if message is None:
                continue
            topic, payload = message
            sys.stdout.write(f"{topic} {json.dumps(payload, separators=(',', ':'))}\n")
            sys.stdout.flush()
            received += 1
    if subscriber.bad:
        say(f"{subscriber.bad} messages did not decode")
