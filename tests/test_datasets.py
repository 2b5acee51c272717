"""Sequence download without a network: a zip served from 127.0.0.1 and from a file:// URL."""

from __future__ import annotations

import argparse
import hashlib
import http.server
import io
import json
import threading
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from eventgeom.io import read_calib, read_events
from eventgeom.realdata import datasets
from eventgeom.realdata.datasets import (
    MARKER,
    SEQUENCES,
    ChecksumError,
    DownloadError,
    OfflineError,
    fetch,
    fetched_sequence_dir,
)


def _archive(seed: int, top: str = "") -> bytes:
    """A small sequence archive: 2000 random events, a calibration, one frame index line."""
    rng = np.random.default_rng(seed)
    n = 2000
    t = np.sort(rng.integers(0, 10**9, n)) / 1e9
    lines = [f"{ti:.9f} {x} {y} {p}" for ti, x, y, p in
             zip(t, rng.integers(0, 240, n), rng.integers(0, 180, n), rng.integers(0, 2, n))]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(top + "events.txt", "\n".join(lines) + "\n")
        z.writestr(top + "calib.txt", "199.09 198.73 132.19 110.19 -0.368 0.150 -0.0003 -0.0003 0.0\n")
        z.writestr(top + "groundtruth.txt", "0.0 0 0 0 0 0 0 1\n")
        z.writestr(top + "images.txt", "0.0 images/frame_00000000.png\n")
        z.writestr(top + "images/frame_00000000.png", bytes(rng.integers(0, 256, 3000, dtype=np.uint8)))
    return buf.getvalue()


class _Server:
    """``http.server`` in a thread serving one archive, with ``Range`` support and an optional cut."""

    def __init__(self, payload: bytes) -> None:
        self.payload = payload
        self.cut_at: int | None = None  # close the connection after this many bytes, once
        self.requests: list[str | None] = []  # the Range header of every GET
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - http.server's naming
                rng = self.headers.get("Range")
                server.requests.append(rng)
                data, start = server.payload, 0
                if rng:
                    start = int(rng.removeprefix("bytes=").split("-")[0])
                    if start >= len(data):
                        self.send_response(416)
                        self.end_headers()
                        return
                    self.send_response(206)
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                else:
                    self.send_response(200)
                body = data[start:]
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if server.cut_at is not None:
                    body, server.cut_at = body[:server.cut_at], None
                    self.wfile.write(body)
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/seq.zip"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def served() -> Iterator[_Server]:
    s = _Server(_archive(0))
    yield s
    s.close()


def _quiet(msgs: list[str]):
    return msgs.append


def test_table_has_the_planar_sequences() -> None:
    for name in ("shapes_rotation", "shapes_6dof", "shapes_translation", "poster_6dof"):
        assert SEQUENCES[name].url == f"{datasets.BASE_URL}{name}.zip"
    known = [s for s in SEQUENCES.values() if s.sha256 is not None]
    assert all(len(s.sha256) == 64 and s.size for s in known)


def test_download_verify_unpack(tmp_path: Path, served: _Server) -> None:
    sha = hashlib.sha256(served.payload).hexdigest()
    msgs: list[str] = []
    assert fetched_sequence_dir("demo", tmp_path) is None
    out = fetch("demo", tmp_path, url=served.url, sha256=sha, progress=False, log=_quiet(msgs))
    assert out == tmp_path / "ecd_demo" == fetched_sequence_dir("demo", tmp_path)
    assert json.loads((out / MARKER).read_text())["sha256"] == sha
    ev = read_events(out / "events.txt", width=240, height=180)
    assert len(ev) == 2000
    assert read_calib(out / "calib.txt").width == 240
    assert (out / "images" / "frame_00000000.png").stat().st_size == 3000
    assert not (tmp_path / "ecd_demo.zip").exists()  # archive removed after unpacking
    assert any("SHA-256 verified" in m for m in msgs)
    # a second call finds it and does not download again
    n = len(served.requests)
    fetch("demo", tmp_path, url=served.url, sha256=sha, progress=False, log=_quiet(msgs))
    assert len(served.requests) == n and "already present" in msgs[-1]


def test_resume_after_a_cut(tmp_path: Path, served: _Server) -> None:
    half = len(served.payload) // 2
    served.cut_at = half
    msgs: list[str] = []
    with pytest.raises(OfflineError, match="resume"):
        fetch("demo", tmp_path, url=served.url, progress=False, log=_quiet(msgs))
    part = tmp_path / "ecd_demo.zip.part"
    assert part.stat().st_size == half
    out = fetch("demo", tmp_path, url=served.url, sha256=hashlib.sha256(served.payload).hexdigest(),
                progress=True, log=_quiet(msgs))  # the tqdm bar (on stderr) starting at the resume point
    assert served.requests == [None, f"bytes={half}-"]  # the second request asked only for the rest
    assert any(f"resuming at {half}" in m for m in msgs)
    assert len(read_events(out / "events.txt")) == 2000


def test_checksum_failure_removes_the_file(tmp_path: Path, served: _Server) -> None:
    with pytest.raises(ChecksumError, match="does not match"):
        fetch("demo", tmp_path, url=served.url, sha256="0" * 64, progress=False, log=_quiet([]))
    assert not (tmp_path / "ecd_demo.zip").exists()
    assert not (tmp_path / "ecd_demo.zip.part").exists()
    assert not (tmp_path / "ecd_demo").exists()
    with pytest.raises(ChecksumError, match="expected 12"):
        fetch("demo", tmp_path, url=served.url, size=12, progress=False, log=_quiet([]))


def test_corrupt_archive_without_checksum(tmp_path: Path) -> None:
    data = bytearray(_archive(1))
    i = data.find(b"events.txt") + 200  # inside the compressed events
    data[i:i + 8] = bytes(8 - k for k in range(8))
    s = _Server(bytes(data))
    try:
        msgs: list[str] = []
        with pytest.raises(ChecksumError):
            fetch("demo", tmp_path, url=s.url, progress=False, log=_quiet(msgs))
        assert any("no known checksum" in m for m in msgs)
        assert not (tmp_path / "ecd_demo.zip").exists() and not (tmp_path / "ecd_demo").exists()
    finally:
        s.close()


def test_file_url_and_top_folder(tmp_path: Path) -> None:
    src = tmp_path / "src" / "seq.zip"
    src.parent.mkdir()
    src.write_bytes(_archive(2, top="shapes_demo/"))
    msgs: list[str] = []
    out = fetch("demo", tmp_path / "data", url=src.as_uri(), progress=False, log=_quiet(msgs))
    assert (out / "events.txt").is_file() and (out / "images.txt").is_file()  # top folder stripped
    assert any("verified by size" in m for m in msgs)


def test_not_a_sequence(tmp_path: Path) -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("readme.txt", "hello")
    src = tmp_path / "other.zip"
    src.write_bytes(buf.getvalue())
    with pytest.raises(DownloadError, match="events.txt"):
        fetch("other", tmp_path / "data", url=src.as_uri(), progress=False, log=_quiet([]))


def test_existing_folder_not_made_by_fetch(tmp_path: Path, served: _Server) -> None:
    """An excerpt already at ecd_<name>/ is neither taken for the full sequence nor overwritten."""
    excerpt = tmp_path / "ecd_demo"
    excerpt.mkdir()
    (excerpt / "events.txt").write_text("0.0 1 2 1\n")
    with pytest.raises(DownloadError, match="not made by 'data fetch'"):
        fetch("demo", tmp_path, url=served.url, progress=False, log=_quiet([]))
    assert (excerpt / "events.txt").read_text() == "0.0 1 2 1\n" and fetched_sequence_dir("demo", tmp_path) is None
    out = fetch("demo", tmp_path, url=served.url, force=True, progress=False, log=_quiet([]))
    assert len(read_events(out / "events.txt")) == 2000


def test_unknown_name() -> None:
    with pytest.raises(ValueError, match="unknown sequence 'nope'"):
        fetch("nope")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="eventgeom")
    datasets.register_cli(parser.add_subparsers(dest="command", required=True))
    return parser


def test_cli_offline_exit_code_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a port nothing listens on: connection refused, as with no network
    s = _Server(b"")
    url = s.url
    s.close()
    args = _parser().parse_args(["data", "fetch", "shapes_rotation", "--dest", str(tmp_path), "--url", url,
                                 "--no-progress", "--timeout", "5"])
    assert args.func(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("eventgeom data fetch: offline:") and "Traceback" not in err[0]


def test_cli_fetch_and_list(tmp_path: Path, served: _Server, capsys: pytest.CaptureFixture[str]) -> None:
    args = _parser().parse_args(["data", "fetch", "shapes_6dof", "--dest", str(tmp_path), "--url", served.url,
                                 "--no-progress"])
    assert args.func(args) == 0
    assert (tmp_path / "ecd_shapes_6dof" / "events.txt").is_file()
    args = _parser().parse_args(["data", "list", "--dest", str(tmp_path)])
    assert args.func(args) == 0
    rows = {line.split()[0]: line.split()[1] for line in capsys.readouterr().out.splitlines()}
    assert rows["shapes_6dof"] == "fetched" and rows["poster_6dof"] == "-"
