"""Where a recording goes: an .rrd file, a spawned viewer, a remote viewer, a local server.

Every server this module starts binds the loopback interface only. Rerun 0.41 binds all
interfaces (0.0.0.0) by default in three places, each avoided here: ``rr.serve_grpc`` and
``rr.serve_web_viewer`` have no host argument (not used), ``rr.GrpcServerSink`` defaults
``bind_ip='0.0.0.0'`` (given ``LOOPBACK``), and the viewer started by ``rr.spawn`` listens
on 0.0.0.0 (started here with ``--bind 127.0.0.1``).
"""

from __future__ import annotations

from pathlib import Path
import shutil
import sys

import rerun as rr
import rerun_bindings

from ergorow_ros.errors import ParameterError

LOOPBACK = '127.0.0.1'
"""The only address a server started by ergorow listens on."""

VIEWER_PORT = 9876
"""Port of the viewer started with ``spawn=True`` (Rerun's default)."""

URL_SCHEMES = ('rerun://', 'rerun+http://', 'rerun+https://')

Sink = rr.FileSink | rr.GrpcSink | rr.GrpcServerSink


def grpc_url(port: int, host: str = LOOPBACK) -> str:
    """The URL a viewer or an SDK uses to reach a Rerun gRPC server."""
    return f'rerun+http://{host}:{port}/proxy'


def _rerun_executable() -> str | None:
    """The ``rerun`` CLI of this environment, also when its bin/ is not on PATH."""
    sibling = Path(sys.executable).with_name('rerun')
    return shutil.which('rerun') or (str(sibling) if sibling.exists() else None)


def spawn_viewer(port: int = VIEWER_PORT) -> None:
    """Start a native viewer listening on ``127.0.0.1:port`` (or reuse one already there).

    Same as ``rr.spawn(connect=False)`` plus ``--bind 127.0.0.1``, which ``rr.spawn`` cannot
    pass; blocks until the viewer accepts connections. The viewer outlives this process.
    """
    rerun_bindings.spawn(
        port=port, memory_limit='75%', server_memory_limit='1GiB', hide_welcome_screen=False,
        detach_process=True, executable_name='rerun', executable_path=_rerun_executable(),
        extra_args=['--bind', LOOPBACK], extra_env=[('RERUN_APP_ONLY', 'true')],
        headless=False,
    )


def _check_port(name: str, port: int) -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ParameterError(name, port, 'must be an integer port in 1..65535')
    return port


def make_sinks(rrd_path: str | Path | None = None, spawn: bool = False,
               connect_url: str | None = None, serve_port: int | None = None,
               rrd_footer: bool = True) -> list[Sink]:
    """Build the sinks for ``RecordingStream.set_sinks``; any combination, at least one.

    Parameters
    ----------
    rrd_path : str or Path, optional
        Write an .rrd file there (overwritten; its directory must exist).
    rrd_footer : bool
        End the file with Rerun's footer, a manifest of every chunk for random access.
        With it the file sink's memory grows with the recording until the file closes
        (about 2.6 MB per minute of ``ergorow process`` data, more than the manifest's own
        0.4 kB a chunk, docs/benchmarks.md); without it the file is still a valid .rrd
        that the viewer and ``RrdReader.stream`` read, and ``rerun rrd optimize`` can add
        the footer afterwards.
    spawn : bool
        Start a native viewer on ``127.0.0.1:9876`` (:func:`spawn_viewer`) and stream to it.
    connect_url : str, optional
        Stream to a running viewer or server, e.g. ``rerun+http://127.0.0.1:9876/proxy``.
    serve_port : int, optional
        Host a gRPC server on ``127.0.0.1:serve_port`` that viewers connect to
        (:func:`grpc_url`); it buffers the data for late viewers and stops when the
        recording is closed.

    Raises
    ------
    ParameterError
        No sink was asked for, a port is not in 1..65535, or a URL has a foreign scheme.

    """
    if rrd_path is None and not spawn and connect_url is None and serve_port is None:
        raise ParameterError('sinks', None,
                             'need at least one of rrd_path, spawn, connect_url, serve_port')
    if connect_url is not None and not connect_url.startswith(URL_SCHEMES):
        raise ParameterError('connect_url', connect_url, f'must start with one of {URL_SCHEMES}')
    if serve_port is not None:
        _check_port('serve_port', serve_port)
        if spawn and serve_port == VIEWER_PORT:
            raise ParameterError('serve_port', serve_port,
                                 f'must differ from the spawned viewer port {VIEWER_PORT}')
    sinks: list[Sink] = []
    if rrd_path is not None:
        sinks.append(rr.FileSink(str(rrd_path), write_footer=rrd_footer))
    urls = []
    if spawn:
        spawn_viewer(VIEWER_PORT)
        urls.append(grpc_url(VIEWER_PORT))
    if connect_url is not None:
        urls.append(connect_url)
    sinks.extend(rr.GrpcSink(url) for url in dict.fromkeys(urls))
    if serve_port is not None:
        sinks.append(rr.GrpcServerSink(bind_ip=LOOPBACK, port=serve_port))
    return sinks
