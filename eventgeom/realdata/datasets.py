"""Download public Event-Camera Dataset sequences by name: ``python -m eventgeom data fetch NAME``.

Each sequence is one ``.zip`` on the dataset's server (``events.txt``, ``groundtruth.txt``,
``calib.txt``, ``images.txt``, ``images/``). :func:`fetch` downloads it with resume (HTTP
``Range``) and a progress bar, verifies it (SHA-256 and size where :data:`SEQUENCES` knows them;
otherwise the size the server announces and the zip's own CRC-32 of every member), and unpacks it
into ``data_dir() / "ecd_<name>"``, where :func:`eventgeom.dataset_dir` finds it. ``file://`` URLs
work too. Without a network it raises :class:`OfflineError` (the command prints one line and
exits with status 2). Entry points: :func:`fetch`, :data:`SEQUENCES`, :func:`register_cli`.
"""

from __future__ import annotations

import hashlib
import http.client
import json
import shutil
import sys
import urllib.error
import urllib.parse
import urllib.request
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Sequence", "SEQUENCES", "BASE_URL", "MARKER", "DownloadError", "OfflineError", "ChecksumError", "fetch",
           "sequence_dir", "fetched_sequence_dir", "register_cli"]

#: Where the Event-Camera Dataset (Mueggler et al., IJRR 2017) keeps its sequence archives.
BASE_URL = "https://rpg.ifi.uzh.ch/datasets/davis/"
_CHUNK = 1 << 20
_REQUIRED = ("events.txt", "calib.txt")
#: Written into ``ecd_<name>/`` after a complete, verified fetch (JSON: url, size, sha256, how verified).
MARKER = ".eventgeom-fetch.json"


@dataclass(frozen=True)
class Sequence:
    """One downloadable sequence.

    Attributes
    ----------
    name : str
        ``shapes_rotation`` etc.; unpacked as ``ecd_<name>/``.
    url : str
        The archive.
    size : int or None
        Archive size in bytes when known (else the server's ``Content-Length`` is used).
    sha256 : str or None
        SHA-256 of the archive when known (see ``notes/datasets.md`` for where each comes from).
    """

    name: str
    url: str
    size: int | None = None
    sha256: str | None = None


_NAMES = ("shapes_rotation", "shapes_translation", "shapes_6dof", "poster_rotation", "poster_translation",
          "poster_6dof", "boxes_rotation", "boxes_translation", "boxes_6dof", "hdr_poster", "hdr_boxes",
          "outdoors_walking", "outdoors_running", "dynamic_rotation", "dynamic_translation", "dynamic_6dof",
          "calibration", "office_zigzag", "office_spiral", "urban", "slider_close", "slider_far",
          "slider_hdr_close", "slider_hdr_far", "slider_depth", "simulation_3planes", "simulation_3walls")
# Known archive digests: the dataset publishes none; see notes/datasets.md for how this table is filled.
_KNOWN: dict[str, tuple[int, str]] = {
    "shapes_rotation": (157_446_920, "56aade6bf53dcf73e8fe40905ccac8385cd7606bc9a85103bf2c9f9045117551"),
}
#: Every sequence of the dataset, by name.
SEQUENCES: dict[str, Sequence] = {
    n: Sequence(n, f"{BASE_URL}{n}.zip", *_KNOWN.get(n, (None, None))) for n in _NAMES
}


class DownloadError(RuntimeError):
    """A download that could not complete (HTTP error, wrong size, bad archive)."""


class OfflineError(DownloadError):
    """The server cannot be reached or the connection broke (no network, DNS failure, refused, timeout).

    A partial download is kept: the next :func:`fetch` resumes it.
    """


class ChecksumError(DownloadError):
    """The downloaded archive does not match its known SHA-256 or size (the file is removed)."""


def sequence_dir(name: str, dest: str | Path | None = None) -> Path:
    """Where :func:`fetch` unpacks sequence ``name``: ``dest / "ecd_<name>"`` (default ``data_dir()``)."""
    from ..paths import data_dir

    return (Path(dest) if dest is not None else data_dir()) / f"ecd_{name}"


def fetched_sequence_dir(name: str, dest: str | Path | None = None) -> Path | None:
    """The folder of a complete sequence fetched by :func:`fetch`, or None.

    A folder ``ecd_<name>/`` that :func:`fetch` did not make (such as a shipped excerpt of a
    sequence) does not count: callers fall back to what they have and say so.
    """
    d = sequence_dir(name, dest)
    return d if (d / MARKER).is_file() and (d / "events.txt").is_file() else None


# ---------------------------------------------------------------------------------- download
def _open(url: str, offset: int, timeout: float) -> tuple[Any, int | None, bool]:
    """Open ``url`` from byte ``offset``: ``(stream, total size or None, resumed?)``."""
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme == "file":
        path = Path(urllib.request.url2pathname(parsed.path))
        if not path.is_file():
            raise DownloadError(f"{url}: no such file")
        f = open(path, "rb")  # noqa: SIM115 - closed by the caller
        total = path.stat().st_size
        f.seek(min(offset, total))
        return f, total, offset > 0
    req = urllib.request.Request(url, headers={"User-Agent": "eventgeom-fetch"})
    if offset:
        req.add_header("Range", f"bytes={offset}-")
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)  # noqa: S310 - http(s) or file only
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and offset:  # nothing after offset: the partial file is complete (checked later)
            return _EmptyStream(), offset, True
        raise DownloadError(f"{url}: HTTP {exc.code} {exc.reason}") from exc
    except OSError as exc:  # URLError, timeouts, refused connections
        reason = getattr(exc, "reason", exc)
        raise OfflineError(f"cannot reach {parsed.netloc or url} ({reason}); are you offline?") from exc
    resumed = offset > 0 and resp.status == 206
    length = resp.headers.get("Content-Length")
    total = None
    if resumed:
        crange = resp.headers.get("Content-Range", "")  # "bytes 100-199/200"
        tail = crange.rpartition("/")[2]
        total = int(tail) if tail.isdigit() else (offset + int(length) if length else None)
    elif length is not None:
        total = int(length)
    return resp, total, resumed


class _EmptyStream:
    def read(self, n: int = -1) -> bytes:
        return b""

    def close(self) -> None:
        pass


def _download(url: str, part: Path, expected_size: int | None, *, progress: bool, timeout: float,
              log: Callable[[str], None]) -> int:
    """Append to ``part`` until complete; returns the final size. Resumes a partial file."""
    offset = part.stat().st_size if part.exists() else 0
    if expected_size is not None and offset > expected_size:
        part.unlink()
        offset = 0
    stream, total, resumed = _open(url, offset, timeout)
    if offset and not resumed:
        log(f"server ignored the resume request: restarting from 0 ({offset} bytes discarded)")
        offset = 0
    elif offset:
        log(f"resuming at {offset} bytes")
    total = expected_size if expected_size is not None else total
    from tqdm.auto import tqdm

    try:
        with open(part, "ab" if offset else "wb") as out, \
                tqdm(total=total, initial=offset, unit="B", unit_scale=True, unit_divisor=1024,
                     desc=part.name.removesuffix(".part"), disable=not progress, file=sys.stderr) as bar:
            while True:
                try:
                    chunk = stream.read(_CHUNK)
                except (OSError, http.client.HTTPException) as exc:  # timeout, reset, IncompleteRead
                    raise OfflineError(f"connection lost after {out.tell()} bytes ({exc}); run the same "
                                       "command again to resume") from exc
                if not chunk:
                    break
                out.write(chunk)
                bar.update(len(chunk))
            size = out.tell()
    finally:
        stream.close()
    if total is not None and size < total:
        raise OfflineError(f"connection lost after {size} of {total} bytes; run the same command again to resume")
    return size


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def _unpack(archive: Path, target: Path) -> None:
    """Check every member's CRC, then extract into ``target`` (a single top folder is stripped)."""
    tmp = target.with_name(target.name + ".unpacking")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        with zipfile.ZipFile(archive) as z:
            bad = z.testzip()
            if bad is not None:
                raise ChecksumError(f"{archive.name}: member {bad} fails its CRC-32 check")
            names = [n for n in z.namelist() if not n.endswith("/")]
            tops = {n.split("/", 1)[0] for n in z.namelist()}
            strip = (tops.pop() + "/") if len(tops) == 1 and all("/" in n for n in names) else ""
            rel = [n[len(strip):] for n in names]
            missing = [r for r in _REQUIRED if r not in rel]
            if missing:
                raise DownloadError(f"{archive.name} holds no {', '.join(missing)}: not an Event-Camera "
                                    f"Dataset sequence")
            root = tmp.resolve()
            for n, r in zip(names, rel):
                out = (tmp / r).resolve()
                if root not in out.parents:
                    raise DownloadError(f"{archive.name}: member {n!r} would unpack outside {target}")
                out.parent.mkdir(parents=True, exist_ok=True)
                with z.open(n) as src, open(out, "wb") as dst:
                    shutil.copyfileobj(src, dst, _CHUNK)
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ChecksumError(f"{archive.name} is not a valid zip archive ({exc})") from exc
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    shutil.rmtree(target, ignore_errors=True)
    tmp.rename(target)


def fetch(name: str, dest: str | Path | None = None, *, url: str | None = None, sha256: str | None = None,
          size: int | None = None, force: bool = False, keep_archive: bool = False, progress: bool = True,
          timeout: float = 30.0, log: Callable[[str], None] | None = None) -> Path:
    """Download, verify and unpack one Event-Camera Dataset sequence.

    Parameters
    ----------
    name : str
        A key of :data:`SEQUENCES` (any name when ``url`` is given).
    dest : str or Path or None
        Folder that receives ``ecd_<name>/`` (default :func:`eventgeom.data_dir`).
    url, sha256, size : optional
        Override the table's archive address, SHA-256 (hex) and size in bytes.
    force : bool
        Download again even if the sequence was fetched, and replace an ``ecd_<name>/`` folder that
        :func:`fetch` did not make (without it, such a folder is an error, never overwritten).
    keep_archive : bool
        Keep ``ecd_<name>.zip`` beside the folder (default: removed after unpacking).
    progress : bool
        Show a tqdm progress bar on stderr.
    timeout : float
        Seconds to wait for the server on connect and on each read.
    log : callable or None
        Receives one-line messages (default: print to stderr).

    Returns
    -------
    Path
        The unpacked folder.

    Raises
    ------
    ValueError
        Unknown name without ``url``.
    OfflineError
        Server unreachable; a partial download is kept and resumed next time.
    ChecksumError
        SHA-256 or size mismatch, or a corrupt archive; the downloaded file is removed.
    DownloadError
        Any other failure (HTTP error, archive without ``events.txt``/``calib.txt``, a folder
        ``ecd_<name>/`` not made by :func:`fetch` already there).
    """
    say = log if log is not None else (lambda msg: print(msg, file=sys.stderr))
    if name not in SEQUENCES and url is None:
        raise ValueError(f"unknown sequence {name!r}; known: {', '.join(SEQUENCES)} (or pass url=)")
    seq = SEQUENCES.get(name, Sequence(name, url or ""))
    url = url or seq.url
    sha = (sha256 if sha256 is not None else seq.sha256 if url == seq.url else None)
    want = (size if size is not None else seq.size if url == seq.url else None)
    target = sequence_dir(name, dest)
    if not force and fetched_sequence_dir(name, dest) is not None:
        say(f"{name}: already present at {target} (use --force to download again)")
        return target
    if not force and target.exists():
        raise DownloadError(f"{target} exists but was not made by 'data fetch' (an excerpt or a copy?); "
                            "choose another --dest, or --force to replace it")
    target.parent.mkdir(parents=True, exist_ok=True)
    archive = target.with_name(f"ecd_{name}.zip")
    part = archive.with_name(archive.name + ".part")
    if not archive.exists():
        _download(url, part, want, progress=progress, timeout=timeout, log=say)
        part.replace(archive)
    got = archive.stat().st_size
    if want is not None and got != want:
        archive.unlink()
        raise ChecksumError(f"{name}: archive is {got} bytes, expected {want}; removed it, run again")
    if sha is not None:
        digest = _sha256(archive)
        if digest != sha.lower():
            archive.unlink()
            raise ChecksumError(f"{name}: SHA-256 {digest} does not match the expected {sha}; removed the "
                                f"archive, run again (or check the address {url})")
        say(f"{name}: SHA-256 verified ({got} bytes)")
    else:
        say(f"{name}: no known checksum for this archive; verified by size ({got} bytes) and by the zip's CRC-32 "
            "of every member while unpacking")
    try:
        _unpack(archive, target)
    except DownloadError:
        archive.unlink(missing_ok=True)  # a bad archive would fail the same way next time
        raise
    how = "sha256" if sha is not None else "size and zip CRC-32"
    (target / MARKER).write_text(json.dumps({"name": name, "url": url, "size": got, "sha256": sha,
                                             "verified_by": how}, indent=1) + "\n")
    if not keep_archive:
        archive.unlink()
    say(f"{name}: unpacked into {target}")
    return target


# ---------------------------------------------------------------------------------- command line
def _run_fetch(args: Any) -> int:
    ok = True
    for name in args.names:
        try:
            fetch(name, args.dest, url=args.url, sha256=args.sha256, force=args.force,
                  keep_archive=args.keep_archive, progress=not args.no_progress, timeout=args.timeout)
        except OfflineError as exc:
            print(f"eventgeom data fetch: offline: {exc}", file=sys.stderr)
            return 2
        except PermissionError as exc:
            print(f"eventgeom data fetch: {name}: cannot write there ({exc}); pass --dest DIR or set "
                  "EVENTGEOM_DATA", file=sys.stderr)
            ok = False
        except (DownloadError, ValueError, OSError) as exc:
            print(f"eventgeom data fetch: {name}: {exc}", file=sys.stderr)
            ok = False
    return 0 if ok else 1


def _run_list(args: Any) -> int:
    for seq in SEQUENCES.values():
        where = sequence_dir(seq.name, args.dest)
        have = ("fetched" if fetched_sequence_dir(seq.name, args.dest) is not None
                else "other" if (where / "events.txt").is_file() else "-")
        check = f"sha256 {seq.sha256[:12]}..." if seq.sha256 else "size + zip CRC"
        print(f"{seq.name:<22} {have:<8} {check:<22} {seq.url}")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``data fetch NAME... [--dest DIR]`` and ``data list`` to the top-level command."""
    p = subparsers.add_parser("data", help="public datasets: download Event-Camera Dataset sequences")
    sub = p.add_subparsers(dest="data_command", required=True)
    f = sub.add_parser("fetch", help="download, verify and unpack sequences by name",
                       description="Download Event-Camera Dataset sequences (resumable) into DEST/ecd_<name>/.")
    f.add_argument("names", nargs="+", metavar="NAME", help=f"e.g. {', '.join(list(SEQUENCES)[:3])}")
    f.add_argument("--dest", default=None, help="folder for ecd_<name>/ (default: eventgeom.data_dir())")
    f.add_argument("--url", default=None, help="archive address instead of the dataset's (one NAME)")
    f.add_argument("--sha256", default=None, help="expected SHA-256 of the archive")
    f.add_argument("--force", action="store_true", help="download again even if present")
    f.add_argument("--keep-archive", action="store_true", help="keep the .zip after unpacking")
    f.add_argument("--timeout", type=float, default=30.0, help="seconds per network operation")
    f.add_argument("--no-progress", action="store_true")
    f.set_defaults(func=_run_fetch)
    ls = sub.add_parser("list", help="known sequences: fetched, other (a folder not made by fetch) or absent")
    ls.add_argument("--dest", default=None, help="folder holding ecd_<name>/ (default: eventgeom.data_dir())")
    ls.set_defaults(func=_run_list)
