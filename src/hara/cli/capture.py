"""`hara serve` (stand-in Motive and Pupil Capture) and `hara record` (live capture to a session file)."""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

from hara.cli.app import app
from hara.errors import HaraInputError


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event set by Ctrl-C or SIGTERM, so that a loop stops cleanly (the handlers are restored after)."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


#: How long `hara record`'s receiving threads gather packets before reading them, seconds (below its poll interval).
RECEIVE_GATHER_S = 0.02


def say(text: str) -> None:
    click.echo(f"hara: {text}", err=True)


def status_printer() -> Callable[[str], None]:
    """Print a status line: rewritten in place on a terminal, one line per call otherwise."""
    tty = sys.stderr.isatty()

    def show(line: str) -> None:
        click.echo(f"\r{line[:150]:<150}" if tty else line, err=True, nl=not tty)

    return show


def parse_version(text: str) -> tuple[int, int]:
    try:
        major, minor = (int(part) for part in text.split("."))
    except ValueError:
        raise HaraInputError(f"A NatNet version is MAJOR.MINOR, e.g. 4.1. Got {text!r} instead.") from None
    return major, minor


class Simulated:
    """What --simulate streams: an endless simulated session of a scenario and seed."""

    def __init__(self, scenario: Any, seed: int) -> None:
        self.scenario, self.seed = scenario, seed
        self.scene = SimulatedFrames(scenario, seed).scene


def _served_recording(from_path: Path | None, simulate: bool, scenario_file: Path | None, seed: int) -> Any:
    """The session file to stream, or the simulated lab (a :class:`Simulated`)."""
    from hara.recording_file import read_recording

    if (from_path is None) == (not simulate):
        raise HaraInputError("Say what to stream: --from SESSION.h5 or --simulate (one of them).")
    if from_path is not None:
        recording = read_recording(from_path)
        if len(recording) < 2:
            raise HaraInputError(f"{from_path}: the session has {len(recording)} frames; streaming needs at least 2.")
        return recording
    from hara.sim import Scenario, load_scenario

    scenario = load_scenario(scenario_file) if scenario_file is not None else Scenario()
    say(f"simulating the lab (seed {seed}) as it streams, for as long as it runs")
    return Simulated(scenario, seed)


def source_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """--from / --simulate and how to play it."""
    options = [
        click.option("--from", "from_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
                     help="A session file to stream (played in a loop)."),
        click.option("--simulate", is_flag=True, help="Stream the simulated lab instead of a file."),
        click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
                     help="Scenario YAML for --simulate."),
        click.option("--seed", type=int, default=0, show_default=True, help="Seed of --simulate."),
        click.option("--speed", type=click.FloatRange(min=0.0), default=1.0, show_default=True,
                     help="Multiple of real time (0: as fast as possible)."),
        click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
                     help="Stop after this many seconds [default: run until Ctrl-C]."),
        click.option("--lsl", "lsl", is_flag=True,
                     help="Also publish the session as Lab Streaming Layer outlets 'hara-mocap' and 'hara-gaze'."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def natnet_server_options(func: Callable[..., Any]) -> Callable[..., Any]:
    options = [
        click.option("--host", default="127.0.0.1", show_default=True,
                     help="Address to bind (an interface of this machine; 127.0.0.1 keeps it on this machine)."),
        click.option("--command-port", type=click.IntRange(0, 65535), default=1510, show_default=True),
        click.option("--data-port", type=click.IntRange(0, 65535), default=1511, show_default=True),
        click.option("--multicast", "multicast_group", default=None,
                     help="Stream to this multicast group (Motive's default: 239.255.42.99); needs --interface."),
        click.option("--interface", default=None, help="Address of the interface to send multicast on."),
        click.option("--natnet-version", "natnet_version", default="4.1", show_default=True,
                     help="NatNet version streamed to clients that ask for none."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def _natnet_server(recording: Any, *, host: str, command_port: int, data_port: int, multicast_group: str | None,
                   interface: str | None, natnet_version: str, speed: float) -> Any:
    from hara.capture.natnet.scene_frames import RecordingFeed
    from hara.capture.natnet.server import NatNetServer

    feed: Any
    if isinstance(recording, Simulated):
        feed = SimulatedFrames(recording.scenario, recording.seed)
    else:
        head = recording.scene.skeleton.index(recording.scene.skeleton.head)
        headset = recording.joint_poses[:, head] if head is not None and recording.scene.headset_id is not None else None
        feed = RecordingFeed(recording, loop=True, headset_poses=headset)
    return NatNetServer(feed, host=host, command_port=command_port, data_port=data_port, speed=speed,
                        version=parse_version(natnet_version), multicast_group=multicast_group,
                        multicast_interface=interface, on_event=say)


class SimulatedFrames:
    """An endless simulated session as the stand-in Motive's feed: frames made chunk by chunk, memory flat."""

    def __init__(self, scenario: Any, seed: int) -> None:
        from hara.capture.natnet.scene_frames import FrameMaker, model_definitions_for
        from hara.sim import SimulatedSession

        self.session = SimulatedSession(duration_s=None, seed=seed, scenario=scenario)
        self.scene = self.session.scene
        self.definitions = model_definitions_for(self.scene)
        self.frame_rate_hz = float(self.session.frame_rate_hz)
        self.frame_count: int | None = None
        self._chunks = self.session.chunks()
        self._chunk: Any = None
        self._first = 0
        self._head = self.scene.skeleton.index(self.scene.skeleton.head)
        self._frames = FrameMaker(self.scene)

    def frame_at(self, index: int) -> Any:
        while self._chunk is None or index >= self._first + self._chunk.times_s.size:
            if self._chunk is not None:
                self._first += self._chunk.times_s.size
            self._chunk = next(self._chunks)
        row = index - self._first
        if row < 0:
            raise HaraInputError("The simulated feed streams forward only.")
        chunk = self._chunk
        headset = chunk.joint_poses[row, self._head] if self._head is not None and self.scene.headset_id else None
        return self._frames.frame(index + 1, float(chunk.times_s[row]), chunk.object_poses[row],
                                  chunk.joint_poses[row], headset)


class SimulatedGaze:
    """The same endless simulated session's gaze, as the stand-in Pupil Capture publishes it (camera frame)."""

    def __init__(self, scenario: Any, seed: int) -> None:
        self.scenario, self.seed = scenario, seed

    def batches(self) -> Iterator[Any]:
        from hara.capture.pupil.feed import GazeFeed
        from hara.recording import Recording
        from hara.sim import SimulatedSession

        session = SimulatedSession(duration_s=None, seed=self.seed, scenario=self.scenario)
        scene = session.scene
        head = scene.skeleton.head if scene.headset_id is not None else None
        for chunk in session.chunks():
            if not len(chunk.gaze):
                continue
            part = Recording(scene=scene, times_s=chunk.times_s, object_poses=chunk.object_poses,
                             joint_poses=chunk.joint_poses, gaze=chunk.gaze, source="simulator")
            yield GazeFeed.from_recording(part, headset=head).gaze


class LoopedGaze:
    """A gaze feed played again and again, each lap ``lap_s`` later (as the NatNet feed loops its frames)."""

    def __init__(self, feed: Any, lap_s: float) -> None:
        self.feed = feed
        self.lap_s = lap_s

    def batches(self) -> Iterator[Any]:
        import dataclasses

        lap = 0
        while True:
            count = 0
            for batch in self.feed.batches():
                count += 1
                yield dataclasses.replace(batch, timestamps_s=batch.timestamps_s + lap * self.lap_s)
            if not count:
                return
            lap += 1


def _pupil_server(recording: Any, *, host: str, port: int, speed: float) -> Any:
    from hara.capture.pupil.feed import GazeFeed
    from hara.capture.pupil.server import PupilServer

    if isinstance(recording, Simulated):
        return PupilServer(SimulatedGaze(recording.scenario, recording.seed), host=host, port=port, speed=speed)
    if not len(recording.gaze):
        raise HaraInputError("The session has no gaze to stream as Pupil Capture.")
    head = recording.scene.skeleton.head if recording.scene.headset_id is not None else None
    feed = GazeFeed.from_recording(recording, headset=head)  # the head carries the headset the NatNet side sends
    return PupilServer(LoopedGaze(feed, recording.duration_s), host=host, port=port, speed=speed)


class LslPublisher:
    """Streams a session as Lab Streaming Layer outlets (motion capture, and gaze when it has any), paced
    at ``speed`` times real time and looped, on a thread of its own: what `hara serve ... --lsl` adds."""

    def __init__(self, recording: Any, *, speed: float, mocap_name: str = "hara-mocap",
                 gaze_name: str = "hara-gaze") -> None:
        self.recording = recording
        self.speed = speed
        self.names = (mocap_name, gaze_name)
        self.frames_pushed = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> LslPublisher:
        from hara.capture.lsl import GazeOutlet, MocapOutlet

        self._mocap = MocapOutlet(self.recording.scene, self.names[0])
        self._gaze = GazeOutlet(self.names[1]) if len(self.recording.gaze) else None
        self._thread = threading.Thread(target=self._run, name="hara-lsl-publisher", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        import numpy as np

        from hara.capture.lsl import lsl_clock

        recording, gaze = self.recording, self.recording.gaze
        lap_s = recording.duration_s
        start_lsl, start = lsl_clock(), time.monotonic()
        lap, frame, sample = 0, 0, 0
        while not self._stop.is_set():
            elapsed = (time.monotonic() - start) * self.speed if self.speed > 0 else np.inf
            session_now = recording.times_s[0] + elapsed - lap * lap_s
            frames_due = int(np.searchsorted(recording.times_s, session_now, side="right"))
            rows = slice(frame, frames_due)
            if frames_due > frame:
                stamps = start_lsl + (recording.times_s[rows] + lap * lap_s) / max(self.speed, 1e-9)
                self._mocap.push(stamps, recording.object_poses[rows], recording.joint_poses[rows])
                self.frames_pushed += frames_due - frame
                frame = frames_due
            if self._gaze is not None:
                due = int(np.searchsorted(gaze.times_s, session_now, side="right"))
                if due > sample:
                    part = slice(sample, due)
                    stamps = start_lsl + (gaze.times_s[part] + lap * lap_s) / max(self.speed, 1e-9)
                    self._gaze.push(stamps, gaze.origins[part], gaze.far_points[part], gaze.confidence[part])
                    sample = due
            if frame >= len(recording):
                lap, frame, sample = lap + 1, 0, 0
            self._stop.wait(0.004)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        self._mocap.close()
        if self._gaze is not None:
            self._gaze.close()


def _serve(servers: list[Any], describe: Callable[[], str], duration_s: float | None) -> None:
    show = status_printer()
    with stop_on_signals() as stop:
        for server in servers:
            server.start()
        started = time.monotonic()
        try:
            while not stop.is_set() and (duration_s is None or time.monotonic() - started < duration_s):
                stop.wait(1.0)
                show(describe())
        finally:
            for server in servers:
                server.stop()
    click.echo("", err=True)
    say("stopped")


@app.group()
def serve() -> None:
    """Stand-in devices: stream a session, or the simulated lab, as Motive (NatNet) and Pupil Capture do.

    What hara's tests and `hara record` / `hara live` use when there is no motion-capture
    studio; everything binds to 127.0.0.1 unless --host names an interface.
    """


@serve.command("natnet")
@source_options
@natnet_server_options
def serve_natnet(from_path: Path | None, simulate: bool, scenario_file: Path | None, seed: int,
                 speed: float, duration_s: float | None, lsl: bool, host: str, command_port: int, data_port: int,
                 multicast_group: str | None, interface: str | None, natnet_version: str) -> None:
    """A stand-in Motive: answers NatNet's command port and streams frames in real time (or --speed X)."""
    parse_version(natnet_version)
    recording = _served_recording(from_path, simulate, scenario_file, seed)
    server = _natnet_server(recording, host=host, command_port=command_port, data_port=data_port,
                            multicast_group=multicast_group, interface=interface, natnet_version=natnet_version,
                            speed=speed)
    say(f"stand-in Motive on {host}: command port {command_port}, data port {data_port}, "
        f"{server.feed.frame_rate_hz:.0f} Hz x {speed:g}, {len(recording.scene.objects)} rigid bodies, "
        f"{len(recording.scene.skeleton.joints)} bones; Ctrl-C stops")
    _serve([server, *_lsl_publishers(recording, lsl, speed)],
           lambda: f"NatNet: {server.frames_sent} frames sent to {len(server.clients)} client(s)", duration_s)


def _lsl_publishers(recording: Any, lsl: bool, speed: float) -> list[LslPublisher]:
    if not lsl:
        return []
    if isinstance(recording, Simulated):
        raise HaraInputError("--lsl streams a session file: write one with `hara simulate` and serve it with --from.")
    say("publishing Lab Streaming Layer outlets 'hara-mocap' and 'hara-gaze'")
    return [LslPublisher(recording, speed=speed)]


@serve.command("pupil")
@source_options
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to bind.")
@click.option("--port", type=click.IntRange(0, 65535), default=50020, show_default=True,
              help="Pupil Remote's port (Pupil Capture's default: 50020).")
def serve_pupil(from_path: Path | None, simulate: bool, scenario_file: Path | None, seed: int,
                speed: float, duration_s: float | None, lsl: bool, host: str, port: int) -> None:
    """A stand-in Pupil Capture: answers Pupil Remote and publishes 3D gaze in Pupil's format and clock."""
    recording = _served_recording(from_path, simulate, scenario_file, seed)
    server = _pupil_server(recording, host=host, port=port, speed=speed)
    say(f"stand-in Pupil Capture on {host}: Pupil Remote port {port}; Ctrl-C stops")
    _serve([server, *_lsl_publishers(recording, lsl, speed)],
           lambda: f"Pupil: {server.published} gaze samples published", duration_s)


@serve.command("both")
@source_options
@natnet_server_options
@click.option("--port", type=click.IntRange(0, 65535), default=50020, show_default=True,
              help="Pupil Remote's port.")
def serve_both(from_path: Path | None, simulate: bool, scenario_file: Path | None, seed: int,
               speed: float, duration_s: float | None, lsl: bool, host: str, command_port: int, data_port: int,
               multicast_group: str | None, interface: str | None, natnet_version: str, port: int) -> None:
    """Both stand-ins on one clock: Motive (NatNet) and Pupil Capture streaming the same session."""
    parse_version(natnet_version)
    recording = _served_recording(from_path, simulate, scenario_file, seed)
    natnet = _natnet_server(recording, host=host, command_port=command_port, data_port=data_port,
                            multicast_group=multicast_group, interface=interface, natnet_version=natnet_version,
                            speed=speed)
    pupil = _pupil_server(recording, host=host, port=port, speed=speed)
    say(f"stand-in Motive on {host}:{command_port}/{data_port} and Pupil Capture on {host}:{port}; Ctrl-C stops")
    _serve([natnet, pupil, *_lsl_publishers(recording, lsl, speed)], lambda: f"NatNet: {natnet.frames_sent} frames sent to {len(natnet.clients)} client(s) | "
                                    f"Pupil: {pupil.published} gaze samples published", duration_s)


@app.command()
@click.option("--natnet", "natnet_host", default=None, help="Motive's address (or the stand-in's: 127.0.0.1).")
@click.option("--lsl", "lsl_names", multiple=True,
              help="Record Lab Streaming Layer streams instead of NatNet: the motion-capture stream's name, "
                   "then (repeat --lsl) the gaze stream's; needs --scene.")
@click.option("--command-port", type=click.IntRange(1, 65535), default=1510, show_default=True)
@click.option("--data-port", type=click.IntRange(1, 65535), default=1511, show_default=True)
@click.option("--multicast", "multicast_group", default=None,
              help="Receive Motive's multicast group (e.g. 239.255.42.99) instead of unicast; needs --local.")
@click.option("--local", "local_ip", default="127.0.0.1", show_default=True,
              help="Address of this machine's interface towards Motive.")
@click.option("--natnet-version", "natnet_version", default="4.1", show_default=True,
              help="NatNet version to ask Motive for.")
@click.option("--pupil", "pupil_address", default=None,
              help="Pupil Capture's address, HOST or HOST:PORT (Pupil Remote, default port 50020); without it, "
                   "motion capture alone.")
@click.option("--min-confidence", type=click.FloatRange(0.0, 1.0), default=0.6, show_default=True,
              help="Gaze samples below this confidence are not recorded.")
@click.option("--scene", "scene_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Scene YAML naming the rigid bodies [default: built from Motive's model definitions].")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds [default: until Ctrl-C or SIGTERM].")
@click.option("--connect-timeout", type=click.FloatRange(min=0.1), default=5.0, show_default=True,
              help="Seconds to wait for Motive's answer.")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="The new session file (HDF5).")
@click.option("--force", is_flag=True, help="Overwrite the session file if it exists.")
def record(natnet_host: str | None, lsl_names: tuple[str, ...], command_port: int, data_port: int,
           multicast_group: str | None, local_ip: str, natnet_version: str, pupil_address: str | None,
           min_confidence: float, scene_file: Path | None, duration_s: float | None, connect_timeout: float,
           out_path: Path, force: bool) -> None:
    """Record motion capture from Motive (NatNet) or LSL, and gaze from Pupil Capture or LSL, into a session file.

    One host clock stamps every frame; the file is flushed at least once a second, so a crash
    loses at most the last second. Ctrl-C or SIGTERM stops cleanly.
    """
    from hara.scene import load_scene

    if out_path.exists() and not force:
        raise HaraInputError(f"{out_path}: already exists; pass --force to overwrite it.")
    if (natnet_host is None) == (not lsl_names):
        raise HaraInputError("Say where motion capture comes from: --natnet HOST or --lsl NAME (one of them).")
    scene = load_scene(scene_file) if scene_file is not None else None
    if lsl_names:
        _record_lsl(lsl_names, scene, pupil_address=pupil_address, duration_s=duration_s, out_path=out_path,
                    force=force, timeout_s=connect_timeout)
        return
    assert natnet_host is not None
    _record_natnet(natnet_host, scene, command_port=command_port, data_port=data_port,
                   multicast_group=multicast_group, local_ip=local_ip, natnet_version=natnet_version,
                   pupil_address=pupil_address, min_confidence=min_confidence, duration_s=duration_s,
                   connect_timeout=connect_timeout, out_path=out_path, force=force)


def natnet_scene(client: Any, scene: Any, *, host: str, command_port: int, local_ip: str, timeout_s: float) -> Any:
    """Wait for Motive's answer and give the scene: ``scene``, or one made from Motive's model definitions.

    Raises
    ------
    HaraInputError
        When Motive does not answer within ``timeout_s``.
    """
    from hara.capture.sources import scene_from_definitions

    if not client.wait_ready(timeout_s):
        raise HaraInputError(f"{host}:{command_port}: no answer from Motive within {timeout_s:g} s "
                             f"(is it streaming, with this command port, and is --local {local_ip} this "
                             "computer's address on Motive's network?).")
    if scene is None:
        assert client.definitions is not None
        scene, notes = scene_from_definitions(client.definitions)
        for note in notes:
            say(note)
    return scene


def _record_natnet(natnet_host: str, scene: Any, *, command_port: int, data_port: int, multicast_group: str | None,
                   local_ip: str, natnet_version: str, pupil_address: str | None, min_confidence: float,
                   duration_s: float | None, connect_timeout: float, out_path: Path, force: bool) -> None:
    from hara.capture.natnet.client import NatNetClient
    from hara.capture.sources import NatNetMocap, PupilGaze

    # The recorder polls every POLL_S: the receiving threads may gather what arrives for part of that.
    client = NatNetClient(natnet_host, command_port=command_port, data_port=data_port, local_ip=local_ip,
                          multicast_group=multicast_group, version=parse_version(natnet_version), on_event=say,
                          gather_s=RECEIVE_GATHER_S)
    pupil = pupil_client(pupil_address, clock=client.clock, min_confidence=min_confidence, gather_s=RECEIVE_GATHER_S)
    client.start()
    try:
        scene = natnet_scene(client, scene, host=natnet_host, command_port=command_port, local_ip=local_ip,
                             timeout_s=connect_timeout)
        info = client.server_info
        metadata = {"natnet_server": f"{natnet_host}:{command_port}",
                    "natnet_app": "" if info is None else f"{info.app_name} {'.'.join(map(str, info.app_version))}",
                    "natnet_version": ".".join(map(str, client.stream_version))}
        gaze = None
        if pupil is not None:
            pupil.start()
            if not pupil.connected:
                say(f"no answer from Pupil Capture at {pupil_address}: recording motion capture alone until it "
                    "answers")
            if scene.headset_id is None:
                say("the scene names no gaze headset (gaze.headset): Pupil's gaze is taken as world coordinates")
            gaze = PupilGaze(pupil, scene)
            metadata["pupil_capture"] = str(pupil_address)
        _run_recorder(out_path, scene, "natnet", metadata, NatNetMocap(client, scene), gaze, clock=client.clock,
                      duration_s=duration_s, force=force)
    finally:
        client.stop()
        if pupil is not None:
            pupil.stop()


def _record_lsl(names: tuple[str, ...], scene: Any, *, pupil_address: str | None, duration_s: float | None,
                out_path: Path, force: bool, timeout_s: float) -> None:
    from hara.capture.lsl import LslGazeSource, LslMocapSource

    if scene is None:
        raise HaraInputError("Recording Lab Streaming Layer streams needs the scene they carry: give --scene SCENE.yaml.")
    if len(names) > 2:
        raise HaraInputError(f"--lsl takes the motion-capture stream and at most one gaze stream. Got {len(names)}: "
                             f"{', '.join(names)}.")
    if pupil_address is not None:
        raise HaraInputError("With --lsl, name the gaze stream with a second --lsl, not --pupil.")
    clock = time.monotonic
    mocap = LslMocapSource(names[0], scene, clock=clock, timeout_s=timeout_s)
    gaze = LslGazeSource(names[1], clock=clock, timeout_s=timeout_s, scene=scene) if len(names) > 1 else None
    if mocap.channels.missing:
        say(f"the stream {names[0]!r} carries no channels for {', '.join(mocap.channels.missing)}: recorded as untracked")
    try:
        _run_recorder(out_path, scene, "lsl", {"lsl_streams": ", ".join(names)}, mocap, gaze, clock=clock,
                      duration_s=duration_s, force=force)
    finally:
        mocap.close()
        if gaze is not None:
            gaze.close()


def _run_recorder(out_path: Path, scene: Any, source: str, metadata: dict[str, str], mocap: Any, gaze: Any, *,
                  clock: Callable[[], float], duration_s: float | None, force: bool) -> None:
    from hara.capture.recorder import POLL_S, Recorder
    from hara.recording_file import RecordingWriter

    show = status_printer()
    # Flushed a poll earlier than every second, so that a crash loses at most a second (what was flushed
    # last, plus what arrived since the last poll).
    with RecordingWriter(out_path, scene, source=source, metadata=metadata, force=force, device_clocks=True,
                         flush_interval_s=1.0 - POLL_S) as writer, stop_on_signals() as stop:
        recorder = Recorder(writer, mocap, gaze, clock=clock)
        status = recorder.run(duration_s=duration_s, stop=stop, on_status=lambda s: show(s.line()))
    click.echo("", err=True)
    gaze_part = "" if status.gaze is None else f", {status.gaze_samples} gaze samples"
    click.echo(f"wrote {out_path}: {status.frames} frames in {status.elapsed_s:.1f} s{gaze_part}, "
               f"{status.mocap.get('dropped', 0)} dropped, {status.mocap.get('reconnects', 0)} reconnects")


def pupil_client(address: str | None, *, clock: Callable[[], float], min_confidence: float,
                 gather_s: float = 0.0) -> Any:
    """A Pupil client of ``HOST[:PORT]`` (None without an address); ``gather_s`` as :class:`PupilClient` takes it.

    Raises
    ------
    HaraInputError
        For an address that is not HOST or HOST:PORT with a port 1-65535.
    """
    if address is None:
        return None
    from hara.capture.pupil.client import PupilClient

    host, _, port_text = address.partition(":")
    try:
        port = int(port_text) if port_text else 50020
    except ValueError:
        raise HaraInputError(f"--pupil is HOST or HOST:PORT. Got {address!r} instead.") from None
    if not host or not 0 < port < 65536:
        raise HaraInputError(f"--pupil is HOST or HOST:PORT with a port 1-65535. Got {address!r} instead.")

    def event(happened: Any) -> None:
        say(f"Pupil Capture: {happened.message}")

    return PupilClient(host, port, clock=clock, min_confidence=min_confidence, on_event=event, gather_s=gather_s)
