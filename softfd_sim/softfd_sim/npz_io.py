"""softfd data files: plain ``.npz`` archives with a kind, a format version and metadata.

Every file softfd writes (snapshots, POD bases, models) is an uncompressed or
compressed ``.npz`` holding only numeric and string arrays (never objects:
it loads with ``allow_pickle=False``), plus four header entries:

- ``softfd_kind``: what it is (``snapshots``, ``pod_basis``, ``model``, ...);
- ``format_version``: the layout version of that kind;
- ``metadata``: a JSON object (creation time, source, parameters, ...);
- ``content_hash``: SHA-256 over the names, dtypes, shapes and bytes of the
  data arrays (not the header), checked on load: a truncated or altered file
  is refused, and the hash doubles as the file's identity (``basis_id``,
  ``model_id`` in the messages).

Files are written to a temporary name in the target folder and renamed into
place, so a failed write never leaves a half-written file or destroys the
previous one. The format is documented in docs/file_formats.md.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

HEADER = ('softfd_kind', 'format_version', 'metadata', 'content_hash')


class FileFormatError(ValueError):
    """A file is not a valid softfd file of the expected kind and version."""


def content_hash(arrays: dict) -> str:
    """SHA-256 (hex) of named arrays, independent of their order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f'{name}|{a.dtype.str}|{a.shape}|'.encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def save(path, kind: str, version: int, arrays: dict, metadata: dict, compress: bool = False) -> str:
    """Write a softfd ``.npz`` atomically; returns its content hash.

    ``metadata`` must be JSON-serialisable; ``created`` (UTC, ISO 8601) is added.
    """
    path = Path(path)
    clash = set(arrays) & set(HEADER)
    if clash:
        raise ValueError(f'array names reserved for the header: {sorted(clash)}')
    data = {name: np.asarray(value) for name, value in arrays.items()}
    for name, value in data.items():
        if value.dtype == object:
            raise ValueError(f'array {name!r} has dtype object; softfd files hold no pickled data')
    digest = content_hash(data)
    meta = {'created': datetime.now(timezone.utc).isoformat(timespec='seconds'), **metadata}
    header = {'softfd_kind': np.array(kind), 'format_version': np.array(int(version)),
              'metadata': np.array(json.dumps(meta, sort_keys=True)), 'content_hash': np.array(digest)}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.npz', dir=path.parent)
    try:
        with os.fdopen(fd, 'wb') as handle:
            (np.savez_compressed if compress else np.savez)(handle, **header, **data)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return digest


def stored_hash(path) -> str:
    """The content hash a softfd ``.npz`` records, read alone (the arrays are neither read nor checked: `load`
    checks them); FileNotFoundError, or FileFormatError if the file has none."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'{path}: no such file')
    try:
        with np.load(path, allow_pickle=False) as archive:
            return str(archive['content_hash'])
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise FileFormatError(f'{path}: no softfd content hash ({exc})') from None


def load(path, kind: str, versions, required=()) -> tuple[dict, dict, str]:
    """Read and check a softfd ``.npz``.

    Parameters
    ----------
    kind : the expected ``softfd_kind``; versions : the supported format versions;
    required : array names that must be present.

    Returns
    -------
    (arrays, metadata, content_hash)

    Raises
    ------
    FileNotFoundError if there is no file; FileFormatError (a ValueError) naming
    the problem if it is corrupt, truncated, of another kind or version, lacks
    a required array, or fails its content hash.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'{path}: no such file')
    try:
        with np.load(path, allow_pickle=False) as archive:
            entries = {name: archive[name] for name in archive.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise FileFormatError(f'{path}: not a readable .npz file ({exc})') from None
    missing_header = [h for h in HEADER if h not in entries]
    if missing_header:
        raise FileFormatError(f'{path}: not a softfd file (no {", ".join(missing_header)})')
    found_kind = str(entries.pop('softfd_kind'))
    if found_kind != kind:
        raise FileFormatError(f'{path}: a {found_kind!r} file, expected {kind!r}')
    version = int(entries.pop('format_version'))
    if version not in tuple(versions):
        raise FileFormatError(f'{path}: {kind} format version {version} is not supported '
                              f'(this softfd reads {", ".join(map(str, versions))})')
    try:
        metadata = json.loads(str(entries.pop('metadata')))
    except json.JSONDecodeError as exc:
        raise FileFormatError(f'{path}: corrupt metadata ({exc})') from None
    stored = str(entries.pop('content_hash'))
    absent = [name for name in required if name not in entries]
    if absent:
        raise FileFormatError(f'{path}: {kind} file lacks {", ".join(absent)}')
    actual = content_hash(entries)
    if actual != stored:
        raise FileFormatError(f'{path}: content hash mismatch (file altered or damaged)')
    return entries, metadata, stored
