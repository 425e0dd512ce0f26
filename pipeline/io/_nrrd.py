"""NRRD reading and writing (attached and detached headers, multi-file data).

Follows the NRRD0004/0005 specification (teem.sourceforge.net/nrrd/format.html)
and copes with what real files do: the VTK ``headsq`` header combines the
``space:`` field with per-axis ``spacings:`` (not allowed by the spec, and
rejected by ITK) and spreads its data over 93 files with a
``data file: quarter.%d 1 93 1`` pattern.

Orientation: ``space directions`` and ``space origin`` are honoured in any of
the anatomical spaces (converted to LPS). Without directions, ``spacings``
give a diagonal matrix; a ``3D-left-handed`` space is then taken as LPS with
the slice axis reversed (slices stored top down, as ``headsq``'s are), an
assumption recorded in ``metadata["orientation_assumed"]``.
"""

from __future__ import annotations

import gzip
import math
import os
import re
from pathlib import Path

import numpy as np

from ..errors import FormatError, VolumeReadError
from ._atomic import atomic_path
from ._limits import inflate, require_memory
from ._volume import Volume

_TYPES = {
    "int8": "i1", "signed char": "i1", "int8_t": "i1",
    "uint8": "u1", "uchar": "u1", "unsigned char": "u1", "uint8_t": "u1",
    "int16": "i2", "short": "i2", "short int": "i2", "signed short": "i2",
    "signed short int": "i2", "int16_t": "i2",
    "uint16": "u2", "ushort": "u2", "unsigned short": "u2", "unsigned short int": "u2",
    "uint16_t": "u2",
    "int32": "i4", "int": "i4", "signed int": "i4", "int32_t": "i4",
    "uint32": "u4", "uint": "u4", "unsigned int": "u4", "uint32_t": "u4",
    "int64": "i8", "longlong": "i8", "long long": "i8", "long long int": "i8",
    "signed long long": "i8", "signed long long int": "i8", "int64_t": "i8",
    "uint64": "u8", "ulonglong": "u8", "unsigned long long": "u8",
    "unsigned long long int": "u8", "uint64_t": "u8",
    "float": "f4", "double": "f8",
}

# World-axis signs that take each anatomical space to LPS.
_SPACE_TO_LPS = {
    "left-posterior-superior": (1, 1, 1), "lps": (1, 1, 1),
    "right-anterior-superior": (-1, -1, 1), "ras": (-1, -1, 1),
    "left-anterior-superior": (1, -1, 1), "las": (1, -1, 1),
    "scanner-xyz": (1, 1, 1), "3d-right-handed": (1, 1, 1), "3d-left-handed": (1, 1, 1),
}

_CHANNEL_KIND = {3: "RGB-color", 4: "RGBA-color"}

_MAGIC = re.compile(rb"^NRRD000[1-5]$")


def read_nrrd(path: str | os.PathLike) -> Volume:
    """Read a ``.nrrd`` or detached ``.nhdr`` file.

    Returns
    -------
    Volume
        Scalar volumes as (Z, Y, X); a vector axis (``kinds`` not ``domain``,
        or a 4-D image whose first axis has at most 4 samples) becomes the
        trailing channel axis.
    """
    path = Path(path)
    raw, fields, keyvalues, data_offset = _read_header(path)

    dim = _int(fields, "dimension", path)
    sizes = _ints(fields, "sizes", path)
    if len(sizes) != dim:
        raise FormatError(f"{path}: 'sizes' has {len(sizes)} entries for dimension {dim}")
    if dim not in (3, 4):
        raise FormatError(f"{path}: a {dim}-D image, expected a 3-D volume (or 4-D colour volume)")
    type_name = fields.get("type", "").lower()
    if type_name not in _TYPES:
        raise FormatError(f"{path}: unsupported or missing NRRD type {fields.get('type')!r}")
    dtype = np.dtype(_TYPES[type_name])
    if dtype.itemsize > 1:
        endian = fields.get("endian", "").lower()
        if endian not in ("little", "big"):
            raise FormatError(f"{path}: missing or invalid 'endian' field for type {type_name}")
        dtype = dtype.newbyteorder("<" if endian == "little" else ">")
    encoding = fields.get("encoding", "raw").lower()

    count = math.prod(sizes)  # Python ints: no overflow on huge sizes
    data = _read_data(fields, raw, data_offset, path, encoding, dtype, count, sizes)
    arr = data.reshape(sizes[::-1])  # NRRD: first axis fastest

    kinds = fields.get("kinds", "").split()
    channel_axis = None
    if dim == 4:
        channel_axis = 0
        if kinds and kinds[0].lower() == "domain" and kinds[-1].lower() != "domain":
            channel_axis = 3
        if sizes[channel_axis] > 4:
            raise FormatError(f"{path}: 4-D NRRD with {sizes[channel_axis]} samples per voxel")
    spatial = [a for a in range(dim) if a != channel_axis]
    if channel_axis is not None:
        # numpy axis of NRRD axis a is dim-1-a; move the channel axis last.
        arr = np.moveaxis(arr, dim - 1 - channel_axis, -1)
    arr = arr.astype(arr.dtype.newbyteorder("="), copy=False)

    spacing, direction, origin, assumed = _geometry(fields, spatial, dim, path)
    metadata = {"format": "NRRD", "file": path.name}
    if assumed:
        metadata["orientation_assumed"] = assumed
    modality = keyvalues.get("facefem_modality", "unknown")
    units = keyvalues.get("facefem_units", "RGB" if arr.ndim == 4 else "raw")
    if arr.ndim == 4 and modality == "unknown":
        modality = "RGB"
    return Volume(
        np.ascontiguousarray(arr),
        spacing=spacing,
        origin=origin,
        direction=direction,
        modality=modality if modality in ("CT", "MR", "RGB", "labels") else "unknown",
        units=units,
        metadata=metadata,
    )


def write_nrrd(volume: Volume, path: str | os.PathLike, *, compress: bool = True) -> Path:
    """Write ``volume`` as an attached-header NRRD in LPS space (atomically)."""
    arr = volume.array
    rgb = arr.ndim == 4
    dtype_name = {
        "i1": "int8", "u1": "uint8", "i2": "int16", "u2": "uint16", "i4": "int32",
        "u4": "uint32", "i8": "int64", "u8": "uint64", "f4": "float", "f8": "double",
    }[arr.dtype.kind + str(arr.dtype.itemsize)]
    cols = volume.direction * np.asarray(volume.spacing)[None, :]
    dirs = " ".join("(" + ",".join(repr(float(c)) for c in cols[:, a]) + ")" for a in range(3))
    lines = ["NRRD0004", "# written by FaceFEM"]
    lines.append(f"type: {dtype_name}")
    lines.append("space: left-posterior-superior")  # must precede 'space directions'
    if rgb:
        z, y, x, c = arr.shape
        lines += ["dimension: 4", f"sizes: {c} {x} {y} {z}", f"space directions: none {dirs}",
                  f"kinds: {_CHANNEL_KIND.get(c, 'vector')} domain domain domain"]
    else:
        z, y, x = arr.shape
        lines += ["dimension: 3", f"sizes: {x} {y} {z}", f"space directions: {dirs}",
                  "kinds: domain domain domain"]
    lines += [
        "space origin: (" + ",".join(repr(float(o)) for o in volume.origin) + ")",
        "endian: little",
        f"encoding: {'gzip' if compress else 'raw'}",
        f"facefem_modality:={volume.modality}",
        f"facefem_units:={volume.units}",
    ]
    body = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<")).tobytes()
    if compress:
        body = gzip.compress(body, compresslevel=4, mtime=0)  # no time stamp: same data, same file
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(lines) + "\n\n").encode("ascii"))
            fh.write(body)
    return Path(path)


# -- header parsing ----------------------------------------------------------
def _split_header(raw: bytes, path: Path) -> tuple[list[str], int]:
    first = raw.split(b"\n", 1)[0].strip()
    if not _MAGIC.match(first):
        raise FormatError(f"{path}: not a NRRD file (first line is not 'NRRD000x')")
    end = raw.find(b"\n\n")
    if end < 0:
        end = raw.find(b"\r\n\r\n")
        header_end, data_offset = (len(raw), len(raw)) if end < 0 else (end, end + 4)
    else:
        header_end, data_offset = end, end + 2
    try:
        text = raw[:header_end].decode("ascii")
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: NRRD header is not ASCII text") from exc
    return text.splitlines()[1:], data_offset


def _parse_header(lines: list[str], path: Path) -> tuple[dict[str, str], dict[str, str]]:
    fields: dict[str, str] = {}
    keyvalues: dict[str, str] = {}
    for n, line in enumerate(lines, start=2):
        line = line.rstrip("\r")
        if not line or line.startswith("#"):
            continue
        if ":=" in line:
            key, value = line.split(":=", 1)
            keyvalues[key.strip()] = value.strip()
            continue
        if ": " not in line:
            raise FormatError(f"{path}: malformed NRRD header line {n}: {line!r}")
        key, value = line.split(": ", 1)
        key = key.strip().lower()
        if key == "data file" or key == "datafile":
            key = "data file"
        fields[key] = value.strip()
    return fields, keyvalues


def _int(fields: dict[str, str], key: str, path: Path) -> int:
    try:
        return int(fields[key])
    except (KeyError, ValueError) as exc:
        raise FormatError(f"{path}: missing or invalid NRRD field '{key}'") from exc


def _ints(fields: dict[str, str], key: str, path: Path) -> list[int]:
    try:
        values = [int(v) for v in fields[key].split()]
    except (KeyError, ValueError) as exc:
        raise FormatError(f"{path}: missing or invalid NRRD field '{key}'") from exc
    if any(v < 1 for v in values):
        raise FormatError(f"{path}: NRRD sizes must be positive, got {values}")
    return values


def _geometry(fields, spatial, dim, path):
    space = fields.get("space", "").strip().lower()
    signs = np.array(_SPACE_TO_LPS.get(space, (1, 1, 1)), float)
    if space and space not in _SPACE_TO_LPS:
        raise FormatError(f"{path}: unsupported NRRD space {fields.get('space')!r}")
    assumed = ""
    if "space directions" in fields:
        vecs = re.findall(r"\(([^)]*)\)|none", fields["space directions"])
        tokens = fields["space directions"].split()
        if len(tokens) != dim:
            raise FormatError(f"{path}: 'space directions' has {len(tokens)} entries, need {dim}")
        parsed = []
        for tok in tokens:
            if tok.lower() == "none":
                parsed.append(None)
                continue
            try:
                parsed.append(np.array([float(v) for v in tok.strip("()").split(",")]))
            except ValueError as exc:
                raise FormatError(f"{path}: invalid space direction {tok!r}") from exc
        del vecs
        cols = [parsed[a] for a in spatial]
        if any(c is None or c.shape != (3,) for c in cols):
            raise FormatError(f"{path}: 'space directions' must give a 3-vector per spatial axis")
        m = np.stack(cols, axis=1) * signs[:, None]
        spacing = np.linalg.norm(m, axis=0)
        if (spacing <= 0).any():
            raise FormatError(f"{path}: zero-length space direction")
        direction = m / spacing[None, :]
    else:
        if "spacings" in fields:
            try:
                sp = [float(v) for v in fields["spacings"].split()]
            except ValueError as exc:
                raise FormatError(f"{path}: invalid 'spacings' field") from exc
            if len(sp) != dim:
                raise FormatError(f"{path}: 'spacings' has {len(sp)} entries, need {dim}")
            spacing = np.array([sp[a] for a in spatial])
            if not np.isfinite(spacing).all():
                spacing = np.where(np.isfinite(spacing), spacing, 1.0)
        else:
            spacing = np.ones(3)
            assumed = "no spacing in header: 1 mm assumed"
        direction = np.eye(3)
        if space == "3d-left-handed":
            direction = np.diag([1.0, 1.0, -1.0])
            assumed = (assumed + "; " if assumed else "") + (
                "3D-left-handed space without directions: index axes taken as L, P, I"
            )
        elif not space:
            assumed = (assumed + "; " if assumed else "") + "no space: index axes taken as L, P, S"
    if (np.asarray(spacing) <= 0).any():
        raise FormatError(f"{path}: spacing must be positive, got {list(spacing)}")
    origin = np.zeros(3)
    if "space origin" in fields:
        try:
            origin = np.array([float(v) for v in fields["space origin"].strip("() ").split(",")])
        except ValueError as exc:
            raise FormatError(f"{path}: invalid 'space origin' field") from exc
        if origin.shape != (3,):
            raise FormatError(f"{path}: 'space origin' must have 3 entries")
        origin = origin * signs
    return tuple(spacing), direction, tuple(origin), assumed


# -- data --------------------------------------------------------------------
def _data_files(spec: str, base: Path) -> list[Path] | None:
    """Files named by a detached header's ``data file`` field (None: attached)."""
    parts = spec.split()
    if spec.upper().startswith("LIST"):
        return []  # names follow in the header body; handled by caller
    if len(parts) >= 4 and "%" in parts[0]:
        fmt = parts[0]
        try:
            lo, hi, step = int(parts[1]), int(parts[2]), int(parts[3])
        except ValueError as exc:
            raise FormatError(f"invalid 'data file' pattern {spec!r}") from exc
        if step == 0:
            raise FormatError(f"invalid 'data file' pattern {spec!r}: step is 0")
        indices = range(lo, hi + (1 if step > 0 else -1), step)
        try:
            return [base / (fmt % i) for i in indices]
        except (TypeError, ValueError) as exc:
            raise FormatError(f"invalid 'data file' pattern {spec!r}") from exc
    return [base / spec]


def _read_header(path: Path):
    """(raw bytes, fields, key/values, data offset) of a NRRD file."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise VolumeReadError(f"cannot read {path}: {exc.strerror}") from exc
    header, data_offset = _split_header(raw, path)
    fields, keyvalues = _parse_header(header, path)
    return raw, fields, keyvalues, data_offset


def _sources(fields, raw: bytes, data_offset: int, path: Path) -> list[Path] | None:
    """The detached data files of a header (None: the data is attached)."""
    spec = fields.get("data file")
    if spec is None:
        return None
    if spec.upper().startswith("LIST"):
        try:
            names = [ln.strip() for ln in raw[data_offset:].decode("ascii").splitlines()]
        except UnicodeDecodeError:
            raise FormatError(f"{path}: the data file LIST is not ASCII text") from None
        return [path.parent / n for n in names if n]
    return _data_files(spec, path.parent)


def nrrd_data_files(path: str | os.PathLike) -> list[Path]:
    """The data files a detached NRRD header names (empty for an attached one)."""
    path = Path(path)
    raw, fields, _, data_offset = _read_header(path)
    return _sources(fields, raw, data_offset, path) or []


def _read_data(fields, raw, data_offset, path, encoding, dtype, count, sizes):
    nbytes = count * dtype.itemsize
    # the decoded bytes, the joined buffer and the array: about three copies at the peak
    require_memory(3 * nbytes, f"{path.name}: a {' x '.join(map(str, sizes))} "
                               f"{dtype.name} volume")
    sources = _sources(fields, raw, data_offset, path)
    if sources is None:
        chunks = [raw[data_offset:]]
        sources = [path]
    else:
        missing = [str(s) for s in sources if not s.is_file()]
        if missing:
            more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
            raise VolumeReadError(f"{path}: data file {missing[0]} is missing{more}")
        chunks = []
        for s in sources:
            try:
                chunks.append(s.read_bytes())
            except OSError as exc:
                raise VolumeReadError(f"cannot read data file {s}: {exc.strerror}") from exc
    try:
        line_skip = int(fields.get("line skip", 0) or 0)
        byte_skip = int(fields.get("byte skip", 0) or 0)
    except ValueError:
        raise FormatError(f"{path}: 'line skip' and 'byte skip' must be integers") from None
    if line_skip < 0 or byte_skip < -1:
        raise FormatError(f"{path}: 'line skip' must be >= 0 and 'byte skip' >= -1")
    decoded, have = [], 0
    for src, chunk in zip(sources, chunks, strict=True):
        if line_skip:
            n = min(line_skip, len(chunk) + 1)
            chunk = (chunk.split(b"\n", n)[n:] or [b""])[0]
        if encoding in ("gzip", "gz", "bzip2", "bz2"):
            # at most what the header declares is inflated (a bomb stops there)
            limit = max(nbytes - have, 0) + max(byte_skip, 0)
            chunk = inflate(chunk, "zlib" if encoding.startswith("g") else "bz2", limit, src)
        elif encoding in ("ascii", "text", "txt"):
            try:
                values = np.array(chunk.split(), dtype=float).astype(dtype)
            except ValueError as exc:
                raise FormatError(f"{src}: invalid ASCII data") from exc
            decoded.append(values.tobytes())
            continue
        elif encoding != "raw":
            raise FormatError(f"{path}: unsupported NRRD encoding {encoding!r}")
        if byte_skip == -1:
            per = nbytes // len(sources)
            chunk = chunk[len(chunk) - per:] if len(chunk) >= per else chunk
        elif byte_skip:
            chunk = chunk[byte_skip:]
        decoded.append(chunk)
        have += len(chunk)
    data = b"".join(decoded)
    if len(data) < nbytes:
        raise FormatError(
            f"{path}: truncated data: {len(data)} bytes for {count} voxels of "
            f"{dtype.itemsize} bytes (sizes {sizes}) — expected {nbytes}"
        )
    if len(data) > nbytes and fields.get("data file") is not None and len(sources) > 1:
        per = nbytes // len(sources)
        if any(len(d) != per for d in decoded):
            raise FormatError(f"{path}: data files differ in size from {per} bytes each")
    return np.frombuffer(data[:nbytes], dtype=dtype)


