"""Motion capture files as they come: compressed or not, named right or not (ROS-free).

Every reader takes its bytes from :func:`read_bytes`, which undoes xz and gzip compression
(recognised by their magic numbers, whatever the file is called). :func:`detect_format` tells a
file's real format from its first bytes, so a ``.bvh`` that holds an FBX, or a ``take.dat.gz``
that holds a BVH, is read by the right reader. :func:`logical_name` is the name without the
compression suffix (``16_04 - jump.amc.xz`` -> ``16_04 - jump.amc``).
"""

from __future__ import annotations

import gzip
import lzma
import re
from pathlib import Path

from .clip import MocapError

#: suffixes of the motion formats we read (after the compression suffix is removed)
MOTION_SUFFIXES = ('.bvh', '.amc', '.fbx')
#: skeleton files (ASF) that go with AMC motion
SKELETON_SUFFIXES = ('.asf',)
#: compression suffixes, undone by :func:`read_bytes`
COMPRESSED_SUFFIXES = ('.xz', '.gz', '.lzma')

_XZ_MAGIC = b'\xfd7zXZ\x00'
_GZ_MAGIC = b'\x1f\x8b'
_FBX_BINARY_MAGIC = b'Kaydara FBX Binary'

#: largest decompressed size we accept (a guard against a corrupt or hostile archive)
MAX_BYTES = 1 << 30


def logical_name(path: str | Path) -> str:
    """The file name without a compression suffix."""
    name = Path(path).name
    for suffix in COMPRESSED_SUFFIXES:
        if name.lower().endswith(suffix):
            return name[:-len(suffix)]
    return name


def logical_suffix(path: str | Path) -> str:
    """Lower-case suffix of :func:`logical_name` ('.bvh', '.amc', ...; '' when none)."""
    return Path(logical_name(path)).suffix.lower()


def logical_stem(path: str | Path) -> str:
    """:func:`logical_name` without its own suffix (``16_04 - jump.amc.xz`` -> ``16_04 - jump``)."""
    return Path(logical_name(path)).stem


def compression(data: bytes) -> str | None:
    """'xz', 'gzip' or None, from the magic number."""
    if data.startswith(_XZ_MAGIC):
        return 'xz'
    if data.startswith(_GZ_MAGIC):
        return 'gzip'
    return None


def read_bytes(path: str | Path) -> bytes:
    """The file's content, decompressed when it is xz or gzip (by content, not by name)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise MocapError(f'{path}: cannot read: {err.strerror or err}') from None
    kind = compression(data)
    if kind is None:
        return data
    try:
        if kind == 'xz':
            dec = lzma.LZMADecompressor()
            out = dec.decompress(data, max_length=MAX_BYTES)
            if not dec.eof:
                raise EOFError('the compressed stream ends early (truncated file?)' if dec.needs_input
                               else f'more than {MAX_BYTES >> 20} MiB of content')
        else:
            out = gzip.decompress(data)
    except (lzma.LZMAError, OSError, EOFError) as err:
        raise MocapError(f'{path}: corrupt {kind} data: {err}') from None
    return out


def read_text(path: str | Path) -> str:
    """The file's content as text (decompressed; undecodable bytes replaced)."""
    return read_bytes(path).decode('utf-8', errors='replace')


def detect_format(data: bytes) -> str | None:
    """'bvh', 'asf', 'amc' or 'fbx' from the (decompressed) first bytes, None when unknown."""
    if data.startswith(_FBX_BINARY_MAGIC):
        return 'fbx'
    head = data[:4096].decode('utf-8', errors='replace')
    body = '\n'.join(ln for ln in head.splitlines() if ln.strip() and not ln.lstrip().startswith(('#', ';')))
    lead = body.lstrip()
    if lead.startswith('HIERARCHY'):
        return 'bvh'
    if 'FBXHeaderExtension' in head or head.lstrip().startswith('; FBX'):
        return 'fbx'
    text = data.decode('utf-8', errors='replace')
    if re.search(r'^\s*:(version|name|units|root|bonedata)\b', body, re.M) and ':bonedata' in text:
        return 'asf'
    if re.search(r'^\s*:(FULLY-SPECIFIED|DEGREES|RADIANS)\b', body, re.M | re.I) or re.match(r'\d+\s*\n\s*root\b', lead):
        return 'amc'
    return None


def read_head(path: str | Path, n: int = 1 << 16) -> bytes:
    """The first ``n`` bytes of the file's (decompressed) content, decompressing no more than that."""
    path = Path(path)
    try:
        with open(path, 'rb') as f:
            magic = f.read(6)
            f.seek(0)
            kind = compression(magic)
            if kind == 'xz':
                return lzma.LZMADecompressor().decompress(f.read(1 << 16), max_length=n)
            if kind == 'gzip':
                with gzip.GzipFile(fileobj=f) as g:
                    return g.read(n)
            return f.read(n)
    except OSError as err:
        raise MocapError(f'{path}: cannot read: {err.strerror or err}') from None
    except (lzma.LZMAError, EOFError) as err:
        raise MocapError(f'{path}: corrupt {kind} data: {err}') from None


def sniff(path: str | Path) -> str | None:
    """The format of the file at ``path`` by content (see :func:`detect_format`)."""
    return detect_format(read_head(path))


def asf_hint(amc_text: str) -> str | None:
    """The skeleton path an AMC file names in its header (``#!OML:ASF <path>``), if any."""
    for line in amc_text.splitlines()[:20]:
        m = re.match(r'\s*#!OML:ASF\s+(.+?)\s*$', line, re.I)
        if m:
            return m.group(1)
        if line.strip() and not line.lstrip().startswith(('#', ':')):
            break
    return None
