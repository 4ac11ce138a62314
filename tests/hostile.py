"""The harness of the hostile-input tables (``tests/test_bad_inputs.py`` and the tables
beside it): the files every case starts from, the :class:`Case` row and :func:`run_case`.

Every case asserts the exit status (CLI) or the exception type (API), that the message
is one line naming the parameter or file and the value, and that every file that
existed before is byte-identical afterwards (and no file was added: no partial output,
no temporary file left behind). The bounded-resource cases also assert that the
refusal comes before the work (a time bound far below what the work would take).
"""

from __future__ import annotations

import errno
import io
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from ipp_opt.cli import main

WAYPOINTS = "x,y,z\n25,25,45\n10,10,20\n40,15,10\n30,40,15\n"
EARLIER = b"t,x,y,z\nan earlier result that must survive\n"
FAST_S = 1.0  # CPU s: a refusal before the work, far below the seconds or minutes of the work
# (process CPU time, not wall time: other processes on a loaded machine do not count;
# work in child processes would not either, but it would write files, which is checked)


def _png_header(width: int, height: int) -> bytes:
    """A PNG with only a signature, an IHDR chunk and IEND (no pixel data)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b"")


def _npy_header(shape, descr="|b1") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


def _many(n: int) -> str:
    rows = [f"{i % 40 + 1},{(i * 7) % 40 + 1},{10 + i % 5}" for i in range(n)]
    return "x,y,z\n" + "\n".join(rows) + "\n"


FILES: dict[str, bytes] = {
    "wps.csv": WAYPOINTS.encode(),
    "out.csv": EARLIER,
    "far.csv": b"x,y,z\n0,0,10\n1e9,0,10\n",
    "below.csv": b"x,y,z\n0,0,10\n5,0,-1\n",
    "high.csv": b"x,y,z\n0,0,10\n5,0,1000\n",
    "utf16.csv": WAYPOINTS.encode("utf-16"),
    "binary.csv": bytes(range(128, 256)) * 4,
    "nul.csv": b"x,y,z\n0,0,10\n5,\x00,10\n",
    "hugefield.csv": b"x,y,z\n" + b"1" * 200_000 + b",0,10\n",
    "dup.csv": b"x,y,z\n0,0,10\n5,0,10\n5,0,10\n",
    "header.csv": b"a,b,c\n0,0,10\n5,0,10\n",
    "qp101.csv": _many(101).encode(),
    "long.csv": b"x,y,z\n0,0,10\n100000,0,10\n100000,100000,10\n",
    "earlier/summary.json": b'{"formulation": "lawnmower"}\n',
    "earlier/metrics.csv": b"t,entropy_bits\n0,10000\n",
    "odd/summary.json": b"{}\n",
    "odd/sub/notes.txt": b"not a result\n",
    "empty.npy": b"",
    "huge.npy": _npy_header((20000, 20000)),
    "objects.npy": _npy_header((3, 3), descr="|O"),
    "bomb.png": _png_header(15000, 15000),
    "bigimage.png": _png_header(5000, 5000),
    "junk.png": b"\x89PNG not really",
}


@dataclass
class Case:
    """One bad input: ``run(tmp)`` returns (code, message) for the CLI, or raises."""

    id: str
    argv: list[str] | None = None  # CLI (paths relative to tmp)
    call: object = None  # API: callable(tmp) expected to raise
    expect: object = 2  # exit status, or exception type
    words: tuple[str, ...] = ()  # must appear in the message (parameter, value)
    fast: bool = False  # must be refused within FAST_S
    patch: object = None  # callable(monkeypatch) applied first
    extra: dict = field(default_factory=dict)


def _api(fn):
    return fn


def _full_disk_for(name: str):
    def patch(monkeypatch):
        import ipp_opt._files as files

        real = files.os.replace

        def replace(src, dst):
            if Path(dst).name == name:
                raise OSError(errno.ENOSPC, "No space left on device")
            return real(src, dst)

        monkeypatch.setattr(files.os, "replace", replace)

    return patch


def T(*args):  # noqa: N802 - short table rows
    return ["trajectory", *args]


def M(*args):  # noqa: N802
    return ["mission", "--no-progress", "--no-reference", *args]


def _snapshot(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def run_case(
    case: Case, tmp_path: Path, capsys, monkeypatch, files: dict[str, bytes] | None = None
):
    """Lay out ``files`` (default :data:`FILES`) in ``tmp_path``, run ``case`` there and
    assert its contract (status or exception, one-line message with ``case.words``,
    speed when ``case.fast``, and every file as it was)."""
    for name, data in (FILES if files is None else files).items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(data)
    before = _snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    if case.patch is not None:
        case.patch(monkeypatch)
    t0 = time.process_time()
    if case.argv is not None:
        try:
            code = main(list(case.argv))
        except SystemExit as exc:  # argparse's own errors
            code = exc.code
        captured = capsys.readouterr()
        message = captured.err.strip()
        assert code == case.expect, message
        assert captured.out == ""
        assert message.startswith(f"ipp-opt {case.argv[0]}: error:") or message.startswith(
            "ipp-opt: error:"
        ), message
    else:
        with pytest.raises(case.expect) as info:
            case.call(tmp_path)
        message = str(info.value)
    elapsed = time.process_time() - t0
    assert len(message.splitlines()) == 1 and "Traceback" not in message, message
    for word in case.words:
        assert word in message, f"{word!r} not in {message!r}"
    if case.fast:
        assert elapsed < FAST_S, f"took {elapsed:.2f} CPU s: the work started before the check"
    assert _snapshot(tmp_path) == before  # nothing changed, nothing added (no temp files)
