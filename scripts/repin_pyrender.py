"""Rewrite pyrender 0.1.45's wheel metadata so that it accepts PyOpenGL >= 3.1.4.

pyrender's last release pins ``PyOpenGL==3.1.0``, a version that cannot create an
OSMesa context (``cannot import name 'OSMesaCreateContextAttribs'``).  Every PyOpenGL
from 3.1.4 to 3.1.10 works.  Installing a newer PyOpenGL over the pin leaves
``pip check`` failing, so instead we repack the downloaded wheel with a corrected
``Requires-Dist`` line (and a matching RECORD entry) and install that.  Only the
metadata changes; the code inside the wheel is untouched.

Usage: python scripts/repin_pyrender.py IN.whl OUT_DIR
"""
from __future__ import annotations

import base64
import hashlib
import sys
import zipfile
from pathlib import Path

OLD = "Requires-Dist: PyOpenGL (==3.1.0)"
NEW = "Requires-Dist: PyOpenGL (>=3.1.4)"


def _record_hash(data: bytes) -> str:
    digest = hashlib.sha256(data).digest()
    return "sha256=" + base64.urlsafe_b64encode(digest).rstrip(b"=").decode()


def repin(src: Path, out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    dst = out_dir / src.name
    with zipfile.ZipFile(src) as zin:
        names = zin.namelist()
        meta_name = next(n for n in names if n.endswith(".dist-info/METADATA"))
        record_name = next(n for n in names if n.endswith(".dist-info/RECORD"))
        meta = zin.read(meta_name).decode()
        if OLD not in meta and NEW in meta:
            meta_new = meta
        elif OLD in meta:
            meta_new = meta.replace(OLD, NEW)
        else:
            raise SystemExit(f"{src}: unexpected METADATA, no PyOpenGL pin found; refusing to guess")
        meta_bytes = meta_new.encode()
        record_lines = []
        for line in zin.read(record_name).decode().splitlines():
            if line.startswith(meta_name + ","):
                line = f"{meta_name},{_record_hash(meta_bytes)},{len(meta_bytes)}"
            record_lines.append(line)
        with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                if info.filename == meta_name:
                    zout.writestr(info, meta_bytes)
                elif info.filename == record_name:
                    zout.writestr(info, ("\n".join(record_lines) + "\n").encode())
                else:
                    zout.writestr(info, zin.read(info.filename))
    return dst


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    print(repin(Path(sys.argv[1]), Path(sys.argv[2])))
