"""The ``retarget`` command: a thin shell over the library.

Parses arguments, calls the library, and turns library errors (and the operating system's: a
path that cannot be written) into one line on stderr with a non-zero exit code: 1 for a failed
job, 2 for a usage error, 130 after Ctrl-C and 143 after SIGTERM. Both signals stop a run
cleanly: the outputs keep the frames made so far (:mod:`retarget.frame_loop`). ``-v`` shows log
messages and, on an error, the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType

# OpenCV and its FFmpeg print warnings of their own on a bad file or camera; the CLI reports the
# problem itself, in one line. (-8 = AV_LOG_QUIET)
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

from retarget import __version__  # noqa: E402
from retarget.exceptions import RetargetError  # noqa: E402
from retarget.net.defaults import DEFAULT_INTRA_INTERVAL, DEFAULT_QUANT_SCALE  # noqa: E402
from tracking.exceptions import TrackingError  # noqa: E402

logger = logging.getLogger("retarget")


CAMERAS = ("front", "operator")


#: Exit codes after a signal (128 + its number, as a shell reports it).
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class Terminated(BaseException):
    """SIGTERM, raised in the main thread as Ctrl-C raises ``KeyboardInterrupt``.

    A ``BaseException`` like ``KeyboardInterrupt``: ``except Exception`` does not swallow it.
    """


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated("SIGTERM")


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While the command runs, SIGTERM raises :class:`Terminated` (in the main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line: ``retarget: error: ...``."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _frame_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number of frames >= 1; got {text!r}")
    return value


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT, e.g. 640x480; got {text!r}") from err
    return width, height


class _Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal)."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * done / max(total, 1))
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _avatar(args: argparse.Namespace):  # noqa: ANN202 - an Avatar
    """The avatar of ``--avatar MODEL.xml [--avatar-map MAP.toml]``, else the shipped one."""
    from retarget.avatar import load_avatar, load_avatar_model

    model, avatar_map = getattr(args, "avatar", None), getattr(args, "avatar_map", None)
    if model is None:
        if avatar_map is not None:
            raise RetargetError("--avatar-map MAP.toml needs --avatar MODEL.xml (the model it maps)")
        return load_avatar()
    return load_avatar_model(model, avatar_map)


def _bvh_skeleton(args: argparse.Namespace):  # noqa: ANN202 - a TargetSkeleton or None
    """The skeleton of ``--bvh-skeleton FILE.bvh [--bvh-skeleton-map MAP.toml]``, read before the run."""
    if getattr(args, "bvh_skeleton", None) is None:
        if getattr(args, "bvh_skeleton_map", None) is not None:
            raise RetargetError("--bvh-skeleton-map MAP.toml needs --bvh-skeleton FILE.bvh")
        return None
    from retarget.export.bvh_target import read_target_skeleton

    return read_target_skeleton(args.bvh_skeleton, name_map=args.bvh_skeleton_map)


def _cmd_play(args: argparse.Namespace) -> int:
    from retarget.playback import play
    from retarget.render import RenderSettings

    width, height = args.size
    result = play(
        args.files,
        avatar=_avatar(args),
        out=None if args.no_video else args.out,
        png_dir=args.png_dir,
        camera=args.camera,
        settings=RenderSettings(width=width, height=height),
        source_unit=args.source_unit,
        progress=_Progress("rendering"),
        physics=args.physics,
    )
    _report_play(result)
    return 0


def _report_play(result) -> None:  # noqa: ANN001 - a PlayResult
    written = [str(p) for p in (result.video, result.png_dir) if p is not None]
    print(
        f"played {result.frames} frames at {result.fps:g} fps "
        f"({result.render_ms_median:.1f} ms/frame render) -> {', '.join(written)}"
    )
    for note in result.notes:
        print(f"note: {note}")
    if result.clip.total:
        print(
            f"note: {result.clip.total} joint values were beyond the avatar's limits and clipped "
            f"({', '.join(f'{k} x{v}' for k, v in sorted(result.clip.clipped.items()))})"
        )


def _cmd_inspect(args: argparse.Namespace) -> int:
    from retarget.fba import describe

    print(describe(args.file, source_unit=args.source_unit))
    return 0


def _parse_gesture_at(text: str) -> tuple[str, float]:
    name, sep, at = text.rpartition("@")
    if not sep:
        raise RetargetError(f"--gesture takes NAME@SECONDS (e.g. greeting@2.0); got {text!r}")
    try:
        return name, float(at)
    except ValueError as err:
        raise RetargetError(f"--gesture time must be seconds, e.g. greeting@2.0; got {text!r}") from err


def _behaviour_layers(args: argparse.Namespace, avatar):  # noqa: ANN001, ANN202
    from retarget.behaviours.expressions import parse_expression
    from retarget.behaviours.gestures import load_gesture
    from retarget.run import BehaviourLayers

    gestures = []
    for text in args.gesture or []:
        name, at = _parse_gesture_at(text)
        gestures.append((load_gesture(name, avatar=avatar), at))
    expression = parse_expression(args.expression) if args.expression else None
    return BehaviourLayers(
        avatar, gestures=gestures, expression=expression, audio=args.audio, microphone=args.microphone
    )


#: How long ``retarget send FILE --ws`` waits for its first WebSocket client [s].
WS_WAIT_S = 60.0


def _cmd_run(args: argparse.Namespace) -> int:
    from retarget.config import RunConfig
    from retarget.run import run, stderr_progress

    started = time.time()
    if args.config and Path(args.config).is_dir():
        raise RetargetError(f"--config {args.config} is a folder; expected a TOML file")
    config = RunConfig.from_toml(args.config) if args.config else RunConfig()
    if args.no_physics:
        config = dataclasses.replace(config, physics=dataclasses.replace(config.physics, enabled=False))
    source: str | int = args.camera if args.camera is not None else args.video
    if source is None:
        raise RetargetError("give a VIDEO file or --camera N")
    live = isinstance(source, int)
    if args.microphone is not None and not live:
        raise RetargetError(
            "--microphone needs --camera N (a live run); for a video file give its speech with --audio WAV"
        )
    streamer = None
    if args.command == "send" and not (args.to or args.ws):
        raise RetargetError("retarget send needs --to HOST:PORT (UDP) and/or --ws HOST:PORT (WebSocket)")
    avatar = _avatar(args)
    bvh_skeleton = _bvh_skeleton(args)
    if args.to or args.vmc or args.ws:
        from retarget.streaming import FrameStreamer, parse_address

        streamer = FrameStreamer(
            avatar,
            parse_address(args.to) if args.to else None,
            parse_address(args.vmc) if args.vmc else None,
            ws_listen=parse_address(args.ws) if args.ws else None,
            allow_remote=args.allow_remote,
            ws_allowed_origins=args.ws_allow_origin or (),
            quant_scale=args.quant_scale,
            intra_interval=args.intra_interval,
        )
        if streamer.websocket is not None:
            ws = streamer.websocket
            print(
                f"serving the FBA stream to WebSocket clients at {ws.url} (a page: {ws.page_url})",
                file=sys.stderr,
            )
            if not live:  # a file would be over before anyone joined: wait for the first client
                print(f"waiting up to {WS_WAIT_S:g} s for a client before sending the file", file=sys.stderr)
                if not streamer.websocket.wait_for_client(WS_WAIT_S):
                    streamer.close()
                    raise RetargetError(
                        f"no WebSocket client connected to {streamer.websocket.url} within {WS_WAIT_S:g} s"
                    )
    try:
        result = run(
            source,
            args.out,
            config=config,
            avatar=avatar,
            bvh_skeleton=bvh_skeleton,
            max_frames=args.max_frames,
            render=not args.no_render,
            behaviour_layers=_behaviour_layers(args, avatar),
            on_frame=streamer,
            progress=None if live else stderr_progress("retarget " + args.command),
            live_report=(lambda line: print(line, file=sys.stderr)) if live else None,
        )
    except BaseException:
        _report_kept(Path(args.out), since=started)
        raise
    finally:
        if streamer is not None:
            streamer.close()
    if sys.stderr.isatty() and not live:
        sys.stderr.write("\n")
    _report_run(result)
    if streamer is not None:
        seconds = result.frames / result.fps
        print(
            f"sent {streamer.frames} frames, {streamer.bytes} bytes of FBA "
            f"({streamer.bytes * 8 / 1000 / max(seconds, 1e-9):.1f} kbit/s)"
        )
    return 0


def _report_kept(out: Path, *, since: float) -> None:
    """After a run stopped midway: what it kept, from the ``summary.json`` it wrote (on stdout)."""
    path = out / "summary.json"
    try:
        if path.stat().st_mtime < since:
            return  # a previous run's
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return
    if summary.get("interrupted"):
        if sys.stderr.isatty():
            sys.stderr.write("\n")
        kept, why = ", ".join(summary.get("outputs", [])), summary.get("stopped_by")
        print(f"stopped by {why}: kept {summary.get('frames')} frames in {out.resolve()}: {kept}")


def _cmd_receive(args: argparse.Namespace) -> int:
    from retarget.streaming import parse_address, receive

    if args.source:
        from retarget.net.websocket_receiver import parse_url

        parse_url(args.source)  # a bad URL fails before the "receiving" line
    listen: tuple[str, int] | str = args.source or parse_address(args.listen)

    def ready(port: int) -> None:
        where = listen if isinstance(listen, str) else f"{listen[0]}:{port}"
        stops = f"stops {args.idle_timeout:g} s after the stream ends"
        print(f"receiving from {where} ({stops})", file=sys.stderr)

    result = receive(
        listen,
        args.out,
        allow_remote=args.allow_remote,
        fps=args.fps,
        duration_s=args.duration,
        idle_timeout_s=args.idle_timeout,
        render=not args.no_render,
        png_dir=args.png_dir,
        on_ready=ready,
    )
    s = result.stats
    print(
        f"received {s.received} packets ({s.bytes} bytes): {result.frames} frames decoded, {s.lost} lost, "
        f"{s.duplicates} duplicates, {s.dropped_total} dropped -> {', '.join(str(f) for f in result.files)}"
    )
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    from retarget.serve import serve
    from retarget.streaming import parse_address

    def ready(ws) -> None:  # noqa: ANN001 - a WebSocketBroadcaster
        page = ws.page_url if ws.page_built else f"{ws.page_url} (packet counter only: run 'make web')"
        print(f"serving {', '.join(args.files)} on a loop: open {page} (stream {ws.url})", file=sys.stderr)

    result = serve(
        args.files,
        parse_address(args.ws),
        allow_remote=args.allow_remote,
        allowed_origins=args.ws_allow_origin or (),
        quant_scale=args.quant_scale,
        intra_interval=args.intra_interval,
        source_unit=args.source_unit,
        loops=args.loops,
        duration_s=args.duration,
        on_ready=ready,
    )
    r = result
    print(f"served {r.frames} frames ({r.loops} loops, {r.bytes} bytes) to {r.clients} clients")
    return 0


def _cmd_gestures(args: argparse.Namespace) -> int:
    from retarget.avatar import load_avatar
    from retarget.behaviours.gestures import builtin_gestures, load_gesture

    avatar = load_avatar()
    for name, files in builtin_gestures().items():
        gesture = load_gesture(name, avatar=avatar)
        print(f"{name:14s} {gesture.duration_s:4.1f} s  {', '.join(f.name for f in files)}")
    print("(any .bap file works too: retarget gesture PATH.bap)")
    return 0


def _cmd_gesture(args: argparse.Namespace) -> int:
    from retarget.behaviours.gestures import load_gesture
    from retarget.playback import play
    from retarget.render import RenderSettings

    avatar = _avatar(args)
    files = load_gesture(args.name, avatar=avatar, source_unit=args.source_unit).files
    result = play(
        files,
        avatar=avatar,
        out=args.out,
        camera=args.camera,
        settings=RenderSettings(width=640, height=480),
        source_unit=args.source_unit,
        progress=_Progress("rendering"),
    )
    _report_play(result)
    return 0


def _report_run(result) -> None:  # noqa: ANN001 - a RunResult
    s = result.summary
    hands = s["hand_tracked_fraction"]
    print(
        f"{s['frames']} frames at {s['source_fps']:g} fps; hands tracked: right {hands['right']:.0%}, "
        f"left {hands['left']:.0%}; head {s['head_tracked_fraction']:.0%}; "
        f"latency {s['stages']['latency']['median_ms']:.1f} ms/frame (median)"
    )
    print(f"outputs in {result.out_dir.resolve()}: {', '.join(s['outputs'])}")


def _cmd_demo(args: argparse.Namespace) -> int:
    from retarget.demo import run_demo

    avatar = _avatar(args)
    report = run_demo(
        args.out,
        progress=lambda line: print(f"demo: {line}"),
        avatar=avatar,
        bvh_skeleton=_bvh_skeleton(args),
    )
    _report_run(report.result)
    scaled = "" if avatar.source is None else f", scaled to {avatar.name} (x{avatar.size_ratio:.3f})"
    print(f"demo: error against the clip's ground truth{scaled} (median / p90):")
    for side, (median, p90) in report.hand_error_cm.items():
        print(f"  {side} hand position   {median:5.1f} / {p90:5.1f} cm")
    print(f"  head turn             {report.turn_error_deg[0]:5.1f} / {report.turn_error_deg[1]:5.1f} deg")
    print(f"  head nick             {report.nick_error_deg[0]:5.1f} / {report.nick_error_deg[1]:5.1f} deg")
    if avatar.source is not None:
        print("demo: hand position by segment of the clip, median right / left [cm]:")
        for segment, sides in report.segment_hand_error_cm.items():
            cells = " / ".join(f"{sides[s]:5.1f}" if s in sides else "    -" for s in ("right", "left"))
            print(f"  {segment:14s} {cells}")
    print(f"demo: input clip and ground truth in {report.clip.video.parent.resolve()}")
    return 0


def _cmd_avatar_check(args: argparse.Namespace) -> int:
    from retarget.avatar.propose import propose_map

    proposal = propose_map(args.model)
    out = args.out or f"{os.path.splitext(os.path.basename(args.model))[0]}.map.toml"
    proposal.write(out)
    print(f"proposed a map for {args.model} -> {out}")
    for line in proposal.found:
        print(f"  found: {line}")
    for line in proposal.missing:
        print(f"  not found: {line}")
    if proposal.map is None:
        print("  no map: name the arms' and the head's bodies in the file yourself")
        return 1
    if proposal.problem is not None:
        print(f"  check failed: {proposal.problem}")
        return 1
    print(f"  the map loads: retarget run VIDEO --avatar {args.model} --avatar-map {out}")
    return 0


def _add_avatar_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--avatar",
        default=None,
        metavar="MODEL.xml",
        help="drive another MJCF humanoid [default: the shipped avatar]",
    )
    parser.add_argument(
        "--avatar-map",
        default=None,
        metavar="MAP.toml",
        help="the avatar's map (hands, arm joints, head, BAP/FAP ids) [default: the map shipped for a known "
        "model; 'retarget avatar check MODEL.xml' proposes one]",
    )


def _add_bvh_skeleton_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bvh-skeleton",
        default=None,
        metavar="FILE.bvh",
        help="write animation.bvh on this file's hierarchy, names and rest offsets (Mixamo, CMU/Biovision, "
        "Bandai Namco, Second Life names recognised)",
    )
    parser.add_argument(
        "--bvh-skeleton-map",
        default=None,
        metavar="MAP.toml",
        help="the BVH skeleton's joint names, [bones] BONE = JOINT (when they are not recognised)",
    )


def _add_source_unit(parser: argparse.ArgumentParser) -> None:
    from retarget.fba import BAP_UNIT_STANDARD, BAP_UNIT_VRENG_DEGREES

    parser.add_argument(
        "--source-unit",
        choices=(BAP_UNIT_STANDARD, BAP_UNIT_VRENG_DEGREES),
        default=None,
        help="angle unit of a BAP file when it cannot be told from the file: VREng's 296-flag "
        f"'3.2' files store degrees x 555.6 ('{BAP_UNIT_VRENG_DEGREES}') [default: detect; "
        f"'{BAP_UNIT_STANDARD}' when undecidable]",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``retarget``."""
    parser = _Parser(
        prog="retarget",
        description="Live body motion from one colour camera to a MuJoCo avatar, as MPEG-4 BAP/FAP.",
    )
    parser.add_argument("--version", action="version", version=f"retarget {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress and tracebacks")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    play = sub.add_parser("play", help="play .bap/.fap files on the avatar and write a video")
    play.add_argument("files", nargs="+", metavar="FILE", help="one .bap and/or one .fap file")
    play.add_argument("--out", default="avatar.mp4", help="output MP4 (H.264) [default: %(default)s]")
    play.add_argument("--no-video", action="store_true", help="write no MP4 (use with --png-dir)")
    play.add_argument("--png-dir", default=None, help="also write every frame as PNG into this folder")
    play.add_argument("--camera", choices=CAMERAS, default="front", help="[default: %(default)s]")
    play.add_argument("--size", type=_size, default=(640, 480), help="WIDTHxHEIGHT [default: 640x480]")
    play.add_argument(
        "--physics",
        action="store_true",
        help="play the file through the simulated avatar (default: kinematic, the file is authoritative)",
    )
    _add_source_unit(play)
    _add_avatar_options(play)
    play.set_defaults(func=_cmd_play)

    inspect = sub.add_parser("inspect", help="describe a .bap/.fap file: header, frames, parameters")
    inspect.add_argument("file", metavar="FILE")
    _add_source_unit(inspect)
    inspect.set_defaults(func=_cmd_inspect)

    run = sub.add_parser("run", help="video or camera in: BAP/FAP, BVH, tracks, videos out")
    run.add_argument("video", nargs="?", metavar="VIDEO", help="a video file or a folder of images")
    run.add_argument("--camera", type=int, default=None, metavar="N", help="a live camera index")
    run.add_argument("--out", default="out/run", help="output folder [default: %(default)s]")
    run.add_argument("--config", default=None, metavar="FILE", help="a TOML config (camera set-up, ...)")
    run.add_argument(
        "--max-frames", type=_frame_count, default=None, metavar="N", help="stop after N frames (N >= 1)"
    )
    run.add_argument("--no-render", action="store_true", help="write no videos (animation files only)")
    run.add_argument(
        "--no-physics",
        action="store_true",
        help="the kinematic avatar: write the IK pose as it is (default: simulated; also [physics] enabled)",
    )
    run.add_argument(
        "--gesture",
        action="append",
        metavar="NAME@SECONDS",
        help="play a gesture at a time, e.g. greeting@2.0 (repeatable)",
    )
    run.add_argument("--expression", metavar="NAME:INTENSITY", help="e.g. joy:0.6 (0-1)")
    run.add_argument("--audio", metavar="WAV", help="speech for the lips (visemes), a WAV file")
    run.add_argument(
        "--microphone",
        nargs="?",
        const="pulse:default",
        default=None,
        metavar="DEVICE",
        help="live speech for the lips (with --camera): an ffmpeg device FORMAT:INPUT, e.g. "
        "pulse:default, oss:/dev/dsp, file:speech.wav [default: %(const)s]",
    )
    run.add_argument("--vmc", metavar="HOST:PORT", help="also send the pose as VMC (OSC/UDP)")
    _add_avatar_options(run)
    _add_bvh_skeleton_options(run)
    run.set_defaults(
        func=_cmd_run,
        to=None,
        ws=None,
        ws_allow_origin=None,
        allow_remote=False,
        quant_scale=DEFAULT_QUANT_SCALE,
        intra_interval=DEFAULT_INTRA_INTERVAL,
    )

    send = sub.add_parser("send", help="run on a video or camera and send FBA packets (and VMC)")
    for action in run._actions:  # the same options as run
        if action.dest not in ("help",):
            send._add_action(action)
    send.add_argument("--to", metavar="HOST:PORT", help="where to send the FBA stream (UDP)")
    send.add_argument(
        "--ws", metavar="HOST:PORT", help="also serve the FBA stream to WebSocket clients (browsers) at /fba"
    )
    send.add_argument("--allow-remote", action="store_true", help="let --ws listen on a non-loopback address")
    send.add_argument(
        "--ws-allow-origin",
        action="append",
        metavar="ORIGIN",
        help="also let browser pages from ORIGIN (e.g. http://192.168.1.20:8000; 'null' for file:// "
        "pages; '*' for any) open the --ws stream; loopback pages and the page at / always may (repeatable)",
    )
    send.add_argument(
        "--quant-scale",
        type=int,
        default=DEFAULT_QUANT_SCALE,
        metavar="Q",
        help="FBA quantiser 1-31 [default: %(default)s]",
    )
    send.add_argument(
        "--intra-interval",
        type=int,
        default=DEFAULT_INTRA_INTERVAL,
        metavar="N",
        help="an intra frame every N frames; lower recovers faster from loss [default: %(default)s]",
    )
    send.set_defaults(func=_cmd_run)

    receive = sub.add_parser("receive", help="receive an FBA stream; write BAP/FAP and avatar.mp4")
    receive.add_argument(
        "--listen", default="127.0.0.1:9000", metavar="HOST:PORT", help="[default: %(default)s]"
    )
    receive.add_argument(
        "--from",
        dest="source",
        metavar="ws://HOST:PORT/fba",
        help="connect to a sender's WebSocket instead of listening for UDP",
    )
    receive.add_argument("--allow-remote", action="store_true", help="bind a non-loopback address")
    receive.add_argument("--out", default="out/received", help="[default: %(default)s]")
    receive.add_argument("--fps", type=float, default=25.0, help="frame rate of the output [Hz]")
    receive.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    receive.add_argument(
        "--idle-timeout", type=float, default=3.0, help="stop S seconds after the last packet"
    )
    receive.add_argument("--no-render", action="store_true", help="write no avatar.mp4")
    receive.add_argument("--png-dir", metavar="DIR", help="also write the frames as PNG files into DIR")
    receive.set_defaults(func=_cmd_receive)

    serve = sub.add_parser("serve", help="stream .bap/.fap files on a loop to the browser page (--ws)")
    serve.add_argument("files", nargs="+", metavar="FILE", help="one .bap and/or one .fap file")
    serve.add_argument("--ws", default="127.0.0.1:8765", metavar="HOST:PORT", help="[default: %(default)s]")
    serve.add_argument(
        "--allow-remote", action="store_true", help="let --ws listen on a non-loopback address"
    )
    serve.add_argument(
        "--ws-allow-origin", action="append", metavar="ORIGIN", help="as for send (repeatable)"
    )
    serve.add_argument(
        "--quant-scale", type=int, default=DEFAULT_QUANT_SCALE, metavar="Q", help="[default: 8]"
    )
    serve.add_argument("--intra-interval", type=int, default=DEFAULT_INTRA_INTERVAL, metavar="N")
    serve.add_argument("--loops", type=int, default=None, metavar="N", help="stop after N passes")
    serve.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    _add_source_unit(serve)
    serve.set_defaults(func=_cmd_serve)

    gestures = sub.add_parser("gestures", help="list the shipped gestures")
    gestures.set_defaults(func=_cmd_gestures)
    gesture = sub.add_parser("gesture", help="render one gesture (shipped name or .bap path)")
    gesture.add_argument("name", metavar="NAME")
    gesture.add_argument("--out", default="gesture.mp4", help="output MP4 [default: %(default)s]")
    gesture.add_argument("--camera", choices=CAMERAS, default="front", help="[default: %(default)s]")
    _add_source_unit(gesture)
    _add_avatar_options(gesture)
    gesture.set_defaults(func=_cmd_gesture)

    demo = sub.add_parser(
        "demo", help="the whole pipeline on the built-in synthetic operator, scored against its truth"
    )
    demo.add_argument("--out", default="out/demo", help="output folder [default: %(default)s]")
    _add_avatar_options(demo)
    _add_bvh_skeleton_options(demo)
    demo.set_defaults(func=_cmd_demo)

    avatar = sub.add_parser(
        "avatar", help="another MJCF humanoid as the avatar: check a model, propose a map"
    )
    avatar_sub = avatar.add_subparsers(dest="avatar_command", metavar="ACTION", parser_class=_Parser)
    avatar_sub.required = True
    check = avatar_sub.add_parser(
        "check",
        help="propose a map for MODEL.xml from its joint and body names, write it, say what is missing",
    )
    check.add_argument("model", metavar="MODEL.xml")
    check.add_argument("--out", default=None, metavar="MAP.toml", help="[default: MODEL.map.toml here]")
    check.set_defaults(func=_cmd_avatar_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        with _sigterm_raises():
            return int(args.func(args))
    except (RetargetError, TrackingError) as err:
        if args.verbose:
            logger.exception("failed")
        print(f"retarget: error: {err}", file=sys.stderr)
        return 1
    except OSError as err:  # a path the library did not check (a folder as a file, no permission)
        if args.verbose:
            logger.exception("failed")
        where = f"{err.filename}: " if err.filename else ""
        print(f"retarget: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("retarget: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_SIGINT
    except Terminated:
        print("retarget: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_SIGTERM


if __name__ == "__main__":
    sys.exit(main())
