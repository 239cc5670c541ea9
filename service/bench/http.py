"""`toonlit bench http`: the service end to end over loopback against the in-process render,
under load, its memory, the preview page's request, the time beyond the draw and the encode,
GL workers, and the cached repeat."""

from __future__ import annotations

import json
import os
import statistics
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from schemas.parse import parse_scene
from service.bench.scenes import preview_scene_doc, standard_scene_doc
from service.bench.timing import machine, rss_kib, where


def run(
    repeat: int,
    requests: int = 1000,
    clients: int = 8,
    workers: list[int] | None = None,
    per_client: int = 40,
) -> dict[str, Any]:
    """The standard scene end to end over HTTP (a `toonlit serve` process on loopback) against
    the in-process render in the same run; then `clients` concurrent clients for `requests`
    requests: throughput, p50/p99, errors, and the server's resident memory."""
    import http.client
    import sys

    from renderer.gl import GLRenderer
    from service.readiness import free_port
    from service.render import render_document

    body = json.dumps(standard_scene_doc()).encode()
    headers = {"Content-Type": "application/json", "Accept": "image/png"}
    port = free_port()
    # the command line through this interpreter, not the `toonlit` script beside it: an install
    # into a folder on PYTHONPATH (scripts/gpu-bench.sh on the GPU machine) has no scripts
    cli = [sys.executable, "-m", "service.cli"]
    serve = [*cli, "serve", "--host", "127.0.0.1", "--port", str(port), "--log-level", "error"]
    # no answer cache: every request below is rendered (the cached repeat is measured after)
    with _served(serve, port, {"TOONLIT_ANSWER_CACHE_BYTES": "0"}) as (proc, info):
        gl_renderer, jit = info.get("gl_renderer", "?"), info.get("jit", "?")

        # one client, alternating with the in-process render so that drift hits both
        renderer = GLRenderer()
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        for _ in range(5):
            _post(conn, body, headers)
            render_document(parse_scene(body), renderer=renderer)
        t_http: list[float] = []
        t_local: list[float] = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            if _post(conn, body, headers) != 200:
                raise RuntimeError("the standard scene failed over HTTP")
            t_http.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            render_document(parse_scene(body), renderer=renderer)
            t_local.append(time.perf_counter() - t0)
        renderer.release()
        conn.close()
        rss_warm = rss_kib(proc.pid)

        lat, errors, wall = _load(port, body, headers, clients, requests)
        rss_end = rss_kib(proc.pid)

        # the preview page's request: the demo knot with every debug image and the dump, as
        # JSON (after the RSS reading, which is about the standard scene's plateau)
        preview_body = json.dumps(preview_scene_doc()).encode()
        preview_headers = {"Content-Type": "application/json", "Accept": "application/json"}
        _load(port, preview_body, preview_headers, 1, 3)  # warm: the first requests compile
        single, failed, _ = _load(port, preview_body, preview_headers, 1, 10)
        if failed:
            raise RuntimeError("the preview scene failed over HTTP")
        preview_lat, preview_errors, preview_wall = _load(
            port, preview_body, preview_headers, clients, 15 * clients
        )
    repeat_client, repeat_server = _cached_repeat(serve, port, body, headers, repeat)
    outside, by_workers = _workers_and_overhead(
        serve, port, body, headers, repeat, clients, workers, per_client
    )
    before_draw = python_path(repeat)
    one = by_workers["1 worker"]["1 client"]
    best = max(by_workers, key=lambda k: by_workers[k][f"{clients} clients"])
    med_http, med_local = statistics.median(t_http), statistics.median(t_local)
    return {
        "benchmark": "http",
        "single_http_median_ms": med_http * 1e3,
        "single_inprocess_median_ms": med_local * 1e3,
        "overhead_ms": (med_http - med_local) * 1e3,
        "goal_overhead_ms": 3.0,
        "clients": clients,
        "requests": len(lat),
        "errors": errors,
        "throughput_rps": len(lat) / wall,
        "p50_ms": lat[len(lat) // 2] * 1e3,
        "p99_ms": lat[min(len(lat) - 1, int(len(lat) * 0.99))] * 1e3,
        "rss_after_warmup_mib": rss_warm / 1024,
        "rss_end_mib": rss_end / 1024,
        "rss_growth_mib": (rss_end - rss_warm) / 1024,
        "goal_rss_growth_mib": 30.0,
        "preview_single_median_ms": statistics.median(single) * 1e3,
        "preview_requests": len(preview_lat),
        "preview_errors": preview_errors,
        "preview_throughput_rps": len(preview_lat) / preview_wall,
        "preview_p50_ms": preview_lat[len(preview_lat) // 2] * 1e3,
        "python_outside_draw_and_encode_ms": outside,
        "goal_python_outside_ms": 2.0,
        "throughput_by_gl_workers": by_workers,
        "best_gl_workers": best,
        "clients_vs_one_ratio": by_workers[best][f"{clients} clients"] / one,
        "goal_clients_vs_one_ratio": 1.6,
        "python_before_draw_back_to_back_ms": before_draw["back_to_back_ms"],
        "python_before_draw_after_draw_ms": before_draw["after_draw_ms"],
        "repeat_client_median_ms": repeat_client,
        "repeat_server_median_ms": repeat_server,
        "goal_repeat_server_ms": 2.0,
        "runs": repeat,
        "gl_renderer": gl_renderer,
        "jit": jit,
        **machine(),
    }


@contextmanager
def _served(
    serve: list[str], port: int, env: dict[str, str] | None = None
) -> Iterator[tuple[Any, dict[str, Any]]]:
    """A `toonlit serve` process (`serve` its command line, listening on `port`, with `env`
    added to the environment), ready: the process and its readiness answer; stopped after."""
    import subprocess

    from service.readiness import wait_ready

    proc = subprocess.Popen(
        serve,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, **(env or {})},
    )
    try:
        info = wait_ready(f"http://127.0.0.1:{port}", proc, timeout=60)
        if info is None:
            raise RuntimeError("toonlit serve did not become ready")
        yield proc, info
    finally:
        proc.terminate()
        proc.wait(20)


def gl_worker_counts(cores: int) -> list[int]:
    """The TOONLIT_GL_WORKERS settings `bench http` compares: 1, 2, one a pair of cores and
    one a core and one more (docs/batch.md, Sizing), within the setting's 16."""
    return sorted({1, 2, max(1, cores // 2), min(cores + 1, 16)})


def _workers_and_overhead(
    serve: list[str],
    port: int,
    body: bytes,
    headers: dict[str, str],
    repeat: int,
    clients: int,
    workers_list: list[int] | None = None,
    per_client: int = 40,
) -> tuple[float, dict[str, dict[str, float]]]:
    """Per request, the time a client waits beyond the draw and the encode (the round trip less
    Server-Timing's lighting, raster, readback and encode: decoding, validation, routing, the
    HTTP stack), one client in a process of its own, median in ms; then, for each GL worker count
    (gl_worker_counts), the throughput (req/s) of one client and of `clients` clients (no
    answer cache). `workers_list` names the counts instead (scripts/gpu_bench.py: 1, 2, 4)."""
    outside: list[float] = []
    by_workers: dict[str, dict[str, float]] = {}
    for workers in workers_list or gl_worker_counts(os.cpu_count() or 1):
        env = {"TOONLIT_ANSWER_CACHE_BYTES": "0", "TOONLIT_GL_WORKERS": str(workers)}
        with _served(serve, port, env):
            if workers == 1:
                outside = _beyond_in_fresh_client(port, body, max(repeat, 5))
            _load(port, body, headers, clients, 4 * clients)  # warm
            rates = {}
            for n in (1, clients):
                lat, _, wall_s = _load(port, body, headers, n, per_client * clients)
                rates[f"{n} client{'s' if n > 1 else ''}"] = len(lat) / wall_s
            by_workers[f"{workers} worker{'s' if workers > 1 else ''}"] = rates
    return statistics.median(outside), by_workers


def _beyond_in_fresh_client(port: int, body: bytes, repeat: int) -> list[float]:
    """beyond_draw_and_encode measured by a client process of its own, as a real client is
    (in the benchmark's process, whose heap the earlier measurements have grown, the same
    server measured 6.0 ms against 3.2-4.1); `body` goes to it on standard input."""
    import subprocess
    import sys

    code = (
        "import sys; from service.bench.http import beyond_draw_and_encode as b; "
        "b(int(sys.argv[1]), sys.stdin.buffer.read(), int(sys.argv[2]))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(port), str(repeat)],
        input=body,
        capture_output=True,
        timeout=600,
        check=True,
    )
    got: list[float] = json.loads(done.stdout)
    return got


def beyond_draw_and_encode(port: int, body: bytes, repeat: int) -> None:
    """Prints, as JSON, what one client waits beyond the draw and the encode for each of
    `repeat` requests of `body` (a scene, answered as PNG) to the server on `port`, after 3 to
    warm up: the round trip less Server-Timing's lighting, raster, readback and encode, in ms."""
    import http.client

    headers = {"Content-Type": "application/json", "Accept": "image/png"}
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    outside: list[float] = []
    for k in range(repeat + 3):
        t0 = time.perf_counter()
        conn.request("POST", "/v1/render", body=body, headers=headers)
        resp = conn.getresponse()
        resp.read()
        wall = (time.perf_counter() - t0) * 1e3
        if resp.status != 200:
            raise RuntimeError(f"the scene answered {resp.status}")
        stages = dict(
            (p.split(";")[0].strip(), float(p.split("dur=")[1]))
            for p in (resp.getheader("Server-Timing") or "").split(",")
            if "dur=" in p
        )
        if k >= 3:  # after the warm-up
            drawn = sum(stages.get(x, 0.0) for x in ("lighting", "raster", "readback", "encode"))
            outside.append(wall - drawn)
    conn.close()
    print(json.dumps(outside))


def python_path(repeat: int) -> dict[str, float]:
    """The Python a render request runs before its draw (parse, limits, entity tag, the
    renderer's scene), in-process on the standard scene, medians in ms: back to back, and
    right after a draw and its encode, as in the service. The two differ by what the draw
    leaves in the CPU caches, not by the work."""
    from renderer.gl import GLRenderer
    from service.http.cache import entity_tag
    from service.http.limits import check_limits
    from service.http.routes import decode_scene
    from service.render import finish_render
    from service.settings import get_settings

    settings = get_settings()
    body = json.dumps(standard_scene_doc()).encode()

    def before_draw() -> Any:
        document = parse_scene(body)
        check_limits(document, settings)
        entity_tag(document, None, "image/png", "bench")
        return decode_scene(settings, document, None)[0]

    renderer = GLRenderer()
    try:
        scene = before_draw()
        for _ in range(5):
            finish_render(scene, renderer.render(scene), 0.0)
        hot: list[float] = []
        cold: list[float] = []
        for _ in range(max(repeat, 10)):
            t0 = time.perf_counter()
            before_draw()
            hot.append(time.perf_counter() - t0)  # the second in a row
            finish_render(scene, renderer.render(scene), 0.0)
            t0 = time.perf_counter()
            before_draw()
            cold.append(time.perf_counter() - t0)
    finally:
        renderer.release()
    return {
        "back_to_back_ms": statistics.median(hot) * 1e3,
        "after_draw_ms": statistics.median(cold) * 1e3,
    }


def _cached_repeat(
    serve: list[str], port: int, body: bytes, headers: dict[str, str], repeat: int
) -> tuple[float, float]:
    """The standard scene asked again and again of a server with its answer cache (the
    default): the client's round trip and the server's own time (Server-Timing's cache dur),
    medians in ms."""
    import http.client

    with _served(serve, port):
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        _post(conn, body, headers)  # rendered once, then kept
        client, server = [], []
        for _ in range(max(repeat, 5)):
            t0 = time.perf_counter()
            conn.request("POST", "/v1/render", body=body, headers=headers)
            resp = conn.getresponse()
            resp.read()
            client.append((time.perf_counter() - t0) * 1e3)
            timing = resp.getheader("Server-Timing") or ""
            if not timing.startswith("cache"):
                raise RuntimeError(f"a repeat was not served from the cache: {timing!r}")
            server.append(float(timing.split("dur=")[1]))
        conn.close()
    return statistics.median(client), statistics.median(server)


def _post(conn: Any, body: bytes, headers: dict[str, str]) -> int:
    """One POST to /v1/render on a keep-alive connection, its answer read whole: the status."""
    conn.request("POST", "/v1/render", body=body, headers=headers)
    resp = conn.getresponse()
    resp.read()
    status: int = resp.status
    return status


def _load(
    port: int, body: bytes, headers: dict[str, str], clients: int, requests: int
) -> tuple[list[float], int, float]:
    """`clients` keep-alive connections sharing `requests` POSTs to /v1/render: the sorted
    latencies (s), the number of errors and the wall time (s)."""
    import http.client
    import threading

    latencies: list[float] = []
    errors = 0
    lock = threading.Lock()
    tickets = iter(range(requests))

    def client() -> None:
        nonlocal errors
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
        while True:
            with lock:
                if next(tickets, None) is None:
                    break
            t0 = time.perf_counter()
            try:
                status = _post(c, body, headers)
            except OSError:
                status = 0
                c.close()
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
            dt = time.perf_counter() - t0
            with lock:
                latencies.append(dt)
                errors += status != 200
        c.close()

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return sorted(latencies), errors, time.perf_counter() - t0


def format_report(r: dict[str, Any]) -> str:
    return (
        f"toonlit bench http ({where(r)}; "
        "server and clients on loopback)\n"
        f"  standard scene, one client: HTTP median {r['single_http_median_ms']:.2f} ms, in-process "
        f"{r['single_inprocess_median_ms']:.2f} ms -> overhead {r['overhead_ms']:.2f} ms "
        f"(goal <= {r['goal_overhead_ms']:.0f} ms; {r['runs']} runs)\n"
        f"  {r['clients']} clients, {r['requests']} requests: {r['throughput_rps']:.1f} req/s, "
        f"p50 {r['p50_ms']:.1f} ms, p99 {r['p99_ms']:.1f} ms, {r['errors']} errors\n"
        f"  server RSS after warm-up {r['rss_after_warmup_mib']:.1f} MiB, at the end "
        f"{r['rss_end_mib']:.1f} MiB: growth {r['rss_growth_mib']:.1f} MiB (goal < {r['goal_rss_growth_mib']:.0f} MiB)\n"
        f"  preview request (demo knot, all 7 images and the dump, JSON): one client median "
        f"{r['preview_single_median_ms']:.1f} ms; {r['clients']} clients, "
        f"{r['preview_requests']} requests: {r['preview_throughput_rps']:.1f} req/s, p50 "
        f"{r['preview_p50_ms']:.1f} ms, {r['preview_errors']} errors\n"
        f"  one client, beyond the draw and the encode (round trip less Server-Timing's "
        f"lighting, raster, readback, encode): {r['python_outside_draw_and_encode_ms']:.2f} ms "
        f"(goal <= {r['goal_python_outside_ms']:.0f} ms)\n"
        f"  Python before the draw (parse, limits, tag, the renderer's scene), in-process: "
        f"{r['python_before_draw_back_to_back_ms']:.2f} ms back to back, "
        f"{r['python_before_draw_after_draw_ms']:.2f} ms right after a draw and its encode\n"
        "  throughput by GL workers: "
        + "; ".join(
            f"{k}: " + ", ".join(f"{n} {v:.1f} req/s" for n, v in rates.items())
            for k, rates in r["throughput_by_gl_workers"].items()
        )
        + f"\n  {r['clients']} clients vs 1 ({r['best_gl_workers']}): "
        f"{r['clients_vs_one_ratio']:.2f}x (goal >= {r['goal_clients_vs_one_ratio']:.1f}x on 4+ "
        "cores)\n"
        f"  the standard scene repeated, from the answer cache: server "
        f"{r['repeat_server_median_ms']:.3f} ms (goal <= {r['goal_repeat_server_ms']:.0f} ms), "
        f"client round trip {r['repeat_client_median_ms']:.2f} ms"
    )
