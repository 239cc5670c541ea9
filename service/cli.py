"""The `toonlit` command line: render, bench (and serve, batch as they arrive)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from renderer.envflags import EnvError, env_flag
from renderer.errors import SceneError
from renderer.gl.context import JIT_OPTIMISE_ENV, GLUnavailable
from schemas.parse import SceneInvalid, parse_scene, scene_error


def _print_invalid(source: str, exc: SceneInvalid) -> None:
    print(f"toonlit: {source}: invalid scene", file=sys.stderr)
    for e in exc.errors:
        loc = ".".join(str(p) for p in e["loc"]) or "(document)"
        print(f"  {loc}: {e['msg']}", file=sys.stderr)


def _read_scene_file(path: Path) -> bytes | None:
    """The scene file's bytes, or None once it said why it cannot be read."""
    try:
        return path.read_bytes()
    except OSError as e:
        print(f"toonlit: cannot read {path}: {e.strerror}", file=sys.stderr)
        return None


def cmd_render(args: argparse.Namespace) -> int:
    from service.render import render_document, write_outputs

    path = Path(args.scene)
    text = _read_scene_file(path)
    if text is None:
        return 2
    if args.server:
        from service.client import render_remote

        return render_remote(args.server, path, Path(args.out))
    try:
        document = parse_scene(text, allow_file=True)
        if document.several():
            from service.render import render_frames, write_frames

            results, frames = render_frames(document, base_dir=path.parent.resolve())
            for warning in results[0].scene.warnings:
                print(f"toonlit: warning: {warning}", file=sys.stderr)
            for name in write_frames(results, frames, Path(args.out)):
                print(Path(args.out) / name)
            return 0
        result = render_document(document, base_dir=path.parent.resolve())
    except SceneInvalid as exc:
        _print_invalid(str(path), exc)
        return 2
    except SceneError as exc:
        _print_invalid(str(path), scene_error(exc))
        return 2
    except GLUnavailable as exc:
        print(f"toonlit: {exc}", file=sys.stderr)
        return 3
    for warning in result.scene.warnings:
        print(f"toonlit: warning: {warning}", file=sys.stderr)
    written = write_outputs(result, Path(args.out))
    # the camera the render used and the box it framed, as a JSON answer reports them, so that
    # a client can place the next render (or a sprite's frame) by the same camera
    from service.frames import bounds_of
    from service.http.answers import camera_used

    camera = {"camera": camera_used(result.scene), "bounds": bounds_of(result.scene)}
    (Path(args.out) / "camera.json").write_text(json.dumps(camera, indent=1))
    for name in [*written, "camera.json"]:
        print(Path(args.out) / name)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from service.http.app import create_app
    from service.http.server import serve
    from service.settings import get_settings

    settings = get_settings()
    return serve(
        create_app(settings),
        host=args.host,
        port=args.port,
        log_level=args.log_level,
        settings=settings,
    )


def cmd_batch(args: argparse.Namespace) -> int:
    from service import batch

    if args.merge:
        try:
            manifest = batch.merge(Path(args.merge), shards=args.shards, wait=args.wait)
        except ValueError as e:
            print(f"toonlit batch --merge: {e}", file=sys.stderr)
            return 2
        s = manifest["summary"]
        print(f"merged {s['scenes']} scenes: {s['done']} done, {s['failed']} failed")
        return 1 if s["failed"] else 0
    if "GALLIVM_PERF" not in os.environ:
        # A batch renders each key many times: llvmpipe's optimising JIT rendered the accuracy
        # table's scenes in 0.83x the time (0.86x with two processes at once) for about 27 ms
        # more a cache miss (docs/accuracy-tiers.md, Benchmarks). The service keeps the quick-compiling default.
        from renderer.gl.context import JIT_OPTIMISE_ENV

        os.environ.setdefault(JIT_OPTIMISE_ENV, "1")
    if args.jobs is not None and args.jobs < 1:
        print(f"toonlit batch: --jobs {args.jobs}: give 1 or more", file=sys.stderr)
        return 2
    if not args.source or not args.out:
        print("toonlit batch: give SOURCE and --out DIR (or --merge DIR)", file=sys.stderr)
        return 2
    try:
        shard = batch.parse_shard(args.shard)
        root = Path(args.root) if args.root else None
        report = batch.run(
            Path(args.source), Path(args.out), jobs=args.jobs, shard=shard, root=root
        )
    except (ValueError, OSError) as e:
        print(f"toonlit batch: {e}", file=sys.stderr)
        return 2
    s = report["manifest"]["summary"]
    if report["interrupted"]:
        done = s["done"]
        print(f"interrupted: {done} done, {report['left']} left; rerun to resume", file=sys.stderr)
        return 130
    label = f" (shard {shard[0]} of {shard[1]}, counting from 0)" if shard[1] > 1 else ""
    # the three counts add up to the scenes
    print(
        f"{s['scenes']} scenes{label}: {report['rendered']} rendered, {report['failed']} "
        f"failed, {report['skipped']} skipped"
    )
    for scene in report["manifest"]["scenes"]:
        if scene["status"] == "failed":
            print(f"  failed {scene['id']}: {scene['message']}", file=sys.stderr)
    return 1 if s["failed"] else 0


def cmd_export(args: argparse.Namespace) -> int:
    """The scene's look as an engine's files (renderer/export), written into --out."""
    from schemas.boundary import to_render_scene
    from service.export import export_files

    path = Path(args.scene)
    text = _read_scene_file(path)
    if text is None:
        return 2
    try:
        document = parse_scene(text, allow_file=True)
        scene = to_render_scene(document, base_dir=path.parent.resolve())
        files, warnings = export_files(document, scene, args.target)
    except SceneInvalid as exc:
        _print_invalid(str(path), exc)
        return 2
    except SceneError as exc:
        _print_invalid(str(path), scene_error(exc))
        return 2
    out = Path(args.out)
    for name, data in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
        print(out / name)
    for warning in warnings:
        print(f"toonlit: warning: {warning}", file=sys.stderr)
    return 0


# Timed repetitions when --repeat is not given: the render ratio moves by 10% between runs of 5
# on a shared 2-core machine, so it and the HTTP overhead take more.
BENCH_REPEAT = {
    "reference": 5,
    "render": 40,
    "specialise": 5,
    "compile": 10,
    "http": 40,
    "finish": 20,
    "encode": 20,
    "batch": 3,
    "frames": 3,
    "accuracy": 5,
    "stability": 40,  # scenes a class
    "placement": 5,
    "page": 5,
}


def cmd_bench(args: argparse.Namespace) -> int:
    from service import bench

    repeat = BENCH_REPEAT[args.which] if args.repeat is None else args.repeat
    if args.which == "accuracy":
        from service.bench import accuracy as bench_accuracy

        out = Path(args.out)
        report = bench_accuracy.run(repeat=repeat, tiny=args.tiny, out=out)
        print(bench_accuracy.format_report(report))
        print(f"wrote {out / 'accuracy.md'}, {out / 'accuracy.png'}, {out / 'accuracy.json'}")
        return 0
    report = bench.run(args.which, repeat)
    print(json.dumps(report, indent=2) if args.json else bench.format_report(report))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="toonlit", description="Toon-lit rendering of glTF scenes.")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a scene file into a folder")
    r.add_argument("scene", help="scene JSON (spec/api.md)")
    r.add_argument("--out", default=".", help="output folder (default: .)")
    r.add_argument("--server", help="render through a running service at this URL instead")
    r.set_defaults(func=cmd_render)

    ex = sub.add_parser("export", help="export a scene's look as a three.js or Godot material")
    ex.add_argument("scene", help="scene JSON (spec/api.md)")
    ex.add_argument("--target", required=True, choices=["threejs", "godot4", "godot3"])
    ex.add_argument("--out", default=".", help="output folder (default: .)")
    ex.set_defaults(func=cmd_export)

    s = sub.add_parser("serve", help="serve the HTTP API and the preview page")
    s.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    s.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    s.add_argument("--log-level", default="info", help="uvicorn log level")
    s.set_defaults(func=cmd_serve)

    bt = sub.add_parser("batch", help="render many scenes (resumable, sharded)")
    bt.add_argument("source", nargs="?", help="a folder of scene files or a JSON-lines manifest")
    bt.add_argument("--out", help="output folder")
    bt.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="render in N processes, the cores split between their rasterisers (default: 1 "
        "up to 2 cores, else one for every 2 cores and every 8 scenes; docs/batch.md, Sizing)",
    )
    bt.add_argument(
        "--shard",
        help="I/N: render shard I of N shards, I counting from 0 to N-1 as a Kubernetes "
        "Indexed Job's JOB_COMPLETION_INDEX does (default from JOB_COMPLETION_INDEX and "
        "JOB_COMPLETIONS)",
    )
    bt.add_argument(
        "--root",
        help="the folder every scene file and mesh.file must lie in, symlinks resolved "
        "(default: the source folder, or the manifest's folder)",
    )
    bt.add_argument(
        "--merge", metavar="DIR", help="join DIR's manifest parts into DIR/manifest.json"
    )
    bt.add_argument(
        "--wait",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="--merge: wait up to SECONDS for the parts still missing (default 0)",
    )
    bt.add_argument(
        "--shards",
        type=int,
        metavar="N",
        help="--merge: the number of shards to expect (default: the parts' own)",
    )
    bt.set_defaults(func=cmd_batch)

    b = sub.add_parser("bench", help="benchmarks that print numbers")
    b.add_argument(
        "which",
        choices=list(BENCH_REPEAT),
        help="which benchmark",
    )
    b.add_argument(
        "--repeat",
        type=int,
        default=None,
        help="timed repetitions, median reported (default: "
        + ", ".join(f"{n} {k}" for k, n in BENCH_REPEAT.items())
        + ")",
    )
    b.add_argument("--json", action="store_true", help="print the report as JSON")
    b.add_argument(
        "--out", default="out/bench-accuracy", help="accuracy: where the table, plot and JSON go"
    )
    b.add_argument("--tiny", action="store_true", help="accuracy: one small scene (a quick check)")
    b.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        # every command may create a GL context, whose driver set-up reads this variable:
        # refuse a bad value before any work starts
        env_flag(JIT_OPTIMISE_ENV, os.environ)
        code: int = args.func(args)
    except EnvError as e:
        print(f"toonlit {args.command}: {e}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
