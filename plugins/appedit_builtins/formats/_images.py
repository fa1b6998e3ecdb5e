"""Reading and writing the images of texture-based formats, shared by their plugins.

Decoders: ``pypng`` for 16-bit PNGs (Pillow, behind imageio, cuts 16-bit
colour PNGs to 8 bits and cannot write them), the ``OpenEXR`` package for EXR
(imageio has no EXR backend without OpenCV or FreeImage), imageio (Pillow)
for everything else: 8-bit PNG, JPEG, TIFF, TGA, BMP.

``read_codes`` returns the stored integers (or floats) with every channel, so
a writer can put back exactly the codes it did not change; ``read_image``
returns values in [0, 1] (or linear floats) with at most three channels.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from appedit_viz.core.atomic import atomic_path
from appedit_viz.core.errors import InputError

IMAGE_EXTENSIONS = (".exr", ".png", ".tif", ".tiff", ".tga", ".bmp", ".jpg", ".jpeg")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JPEG_MAGIC = b"\xff\xd8"
JPEG_QUALITY = 100  # re-encoded JPEG maps: unedited texels and channels (an arm map's AO)
# stay within a few codes of the input (JPEG cannot keep its bits)
JPEG_SUBSAMPLING = 0  # Pillow's 4:4:4; its default 4:2:0 halves the chroma of edited maps


def read_codes(source: Path | bytes, name: Path | str | None = None) -> np.ndarray:
    """The stored pixel values (H, W) or (H, W, C): uint8/uint16 codes, or floats (EXR).

    ``source`` is a file or the encoded bytes (then ``name`` names it in errors).
    """
    label = Path(name) if name is not None else (source if isinstance(source, Path) else None)
    if isinstance(source, Path) and not source.is_file():
        raise InputError("no such image", source)
    try:
        blob = source.read_bytes() if isinstance(source, Path) else bytes(source)
        if blob[:4] == b"\x76\x2f\x31\x01":  # the OpenEXR magic number
            return _read_exr(source if isinstance(source, Path) else blob)
        if _png_bit_depth(blob) == 16:
            return _read_png16(blob)
        return _read_pillow(blob, Path(label).suffix.lower() if label is not None else "")
    except InputError as err:
        raise err.with_path(label) if label is not None else err from None
    except Exception as err:  # decoders raise many types on truncated or foreign files
        raise InputError(f"cannot be read as an image ({type(err).__name__}: {err})",
                         label) from None


def _read_pillow(blob: bytes, suffix: str) -> np.ndarray:
    """8-bit images through imageio (Pillow), as codes other tools read: a 1-bit map
    becomes 0/255 (Pillow's booleans store True as 255, not 1) and a CMYK JPEG becomes
    RGB (JPEG has no alpha: a fourth channel is black ink)."""
    import imageio.v3 as iio

    kwargs = {"extension": suffix} if suffix in IMAGE_EXTENSIONS else {}
    data = np.asarray(iio.imread(blob, **kwargs))
    if data.dtype == bool:
        return np.where(data, np.uint8(255), np.uint8(0))
    if data.ndim == 3 and data.shape[2] == 4 and blob[:2] == JPEG_MAGIC:
        return np.asarray(iio.imread(blob, mode="RGB", **kwargs))
    return data


ORIENTATIONS = {2: "mirrored", 3: "rotated 180", 4: "flipped", 5: "transposed",
                6: "rotated 90", 7: "transversed", 8: "rotated 270"}


def exif_orientation(path: Path) -> str | None:
    """How a JPEG or TIFF asks viewers to turn it (EXIF Orientation), or None if upright.

    Maps are used as stored, as renderers sample them; a viewer that turns the
    picture shows it differently, so readers name such files.
    """
    if path.suffix.lower() not in (".jpg", ".jpeg", ".tif", ".tiff"):
        return None
    import imageio.v3 as iio

    try:
        # Pillow's plugin: imageio's TIFF reader gives no EXIF orientation
        with iio.imopen(path, "r", plugin="pillow") as image:
            tag = image.metadata(exclude_applied=False).get("Orientation", 1)
    except Exception:  # unreadable files are reported when their pixels are read
        return None
    return ORIENTATIONS.get(tag)


def read_image(source: Path | bytes, name: Path | str | None = None
               ) -> tuple[np.ndarray, bool]:
    """(H, W, C <= 3) float64 in [0, 1] (or linear floats) and whether it was integer-coded."""
    label = name if name is not None else source if isinstance(source, Path) else None
    return normalise(read_codes(source, name), label)


def read_stored(source: Path | bytes, name: Path | str | None = None,
                keep_alpha: bool = False) -> tuple[np.ndarray, bool]:
    """(H, W, C <= 3) as stored (alpha dropped unless ``keep_alpha``) and whether it is
    integer-coded: what ``read_image`` decodes, before any conversion (``code_values``
    maps the codes)."""
    label = name if name is not None else source if isinstance(source, Path) else None
    data = _channels(read_codes(source, name), label, keep_alpha)
    if data.dtype.kind != "u" and not np.isfinite(data).all():
        raise InputError("the image has non-finite values", label)
    return data, data.dtype.kind == "u"


def code_values(dtype: np.dtype, srgb: bool = False) -> np.ndarray:
    """float64 value of every code of an integer ``dtype`` (``normalise``'s division,
    then the sRGB decoding if ``srgb``), for decoding by table look-up."""
    dtype = np.dtype(dtype)
    top = np.iinfo(dtype).max
    values = np.arange(top + 1, dtype=np.float64) / top
    return srgb_to_linear(values) if srgb else values


def _channels(data: np.ndarray, path, keep_alpha: bool) -> np.ndarray:
    data = np.asarray(data)
    if data.ndim == 2:
        data = data[:, :, None]
    if data.ndim != 3 or data.shape[2] > 4 or data.size == 0:
        raise InputError(f"unexpected image shape {data.shape}", path)
    if not keep_alpha:
        data = data[:, :, :3] if data.shape[2] >= 3 else data[:, :, :1]
    return data


def normalise(data: np.ndarray, path: Path | str | None = None,
              keep_alpha: bool = False) -> tuple[np.ndarray, bool]:
    """Codes -> float64 (H, W, C); alpha dropped unless ``keep_alpha``."""
    data = _channels(data, path, keep_alpha)
    coded = data.dtype.kind == "u"
    out = data.astype(np.float64)
    if coded:
        out /= np.iinfo(data.dtype).max
    if not np.isfinite(out).all():
        raise InputError("the image has non-finite values", path)
    return out, coded


def _png_bit_depth(blob: bytes) -> int | None:
    if blob[:8] != PNG_MAGIC or len(blob) < 29:
        return None
    return blob[24]


def _read_png16(blob: bytes) -> np.ndarray:
    import png

    width, height, rows, info = png.Reader(bytes=blob).asDirect()
    planes = info["planes"]
    data = np.vstack([np.asarray(row, dtype=np.uint16) for row in rows])
    if data.shape != (height, width * planes):
        raise InputError(f"PNG holds {data.shape} values, expected {(height, width * planes)}")
    return data.reshape(height, width, planes) if planes > 1 else data.reshape(height, width)


def read_png16(path: Path) -> np.ndarray:
    """A 16-bit PNG as uint16 (H, W, C)."""
    codes = read_codes(Path(path))
    return codes[:, :, None] if codes.ndim == 2 else codes


def _read_exr(source: Path | bytes) -> np.ndarray:
    try:
        import OpenEXR
    except ImportError:
        raise InputError("reading EXR needs the OpenEXR package (pip install OpenEXR)") from None
    if isinstance(source, bytes):  # OpenEXR opens files by name only
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / "image.exr").write_bytes(source)
            return _read_exr(Path(tmp) / "image.exr")
    with OpenEXR.File(str(source), separate_channels=True) as exr:
        channels = {k.split(".")[-1].upper(): v.pixels for k, v in exr.channels().items()}
    for names in (("R", "G", "B"), ("Y",)):
        if all(n in channels for n in names):
            return np.stack([channels[n] for n in names], axis=-1)
    if len(channels) == 1:
        return next(iter(channels.values()))
    raise InputError(f"EXR channels {sorted(channels)} hold no R, G, B or Y")


# -- writing -----------------------------------------------------------------------------

def encode_codes(codes: np.ndarray, suffix: str) -> bytes:
    """Encode stored values as the format ``suffix`` names (".png" keeps 8 or 16 bits)."""
    suffix = suffix.lower()
    codes = np.asarray(codes)
    if suffix == ".png" and codes.dtype == np.uint16:
        return encode_png16(codes)
    import imageio.v3 as iio

    # Pillow always: for ".tif" imageio would pick its bundled tifffile, which fails
    options = {"quality": JPEG_QUALITY, "subsampling": JPEG_SUBSAMPLING} \
        if suffix in (".jpg", ".jpeg") else {}
    try:
        return iio.imwrite("<bytes>", codes, extension=suffix, plugin="pillow", **options)
    except (OSError, TypeError, ValueError) as err:  # Pillow: no such mode in this format
        channels = 1 if codes.ndim == 2 else codes.shape[2]
        raise InputError(f"a {codes.dtype.itemsize * 8}-bit {channels}-channel {suffix} image "
                         f"cannot be written (Pillow: {err})") from None


PNG16_COMPRESSION = 1  # zlib level: every level is lossless, the fastest keeps writing cheap
ROWS_PER_BLOCK = 256  # rows converted to big-endian bytes at a time


def encode_png16(codes: np.ndarray, compression: int = PNG16_COMPRESSION) -> bytes:
    """uint16 codes as a PNG; pypng gets rows already packed big-endian (its own
    packing goes value by value in Python)."""
    import png

    height, width = codes.shape[:2]
    planes = 1 if codes.ndim == 2 else codes.shape[2]
    writer = png.Writer(width, height, greyscale=planes in (1, 2), alpha=planes in (2, 4),
                        bitdepth=16, compression=compression)
    buf = io.BytesIO()
    writer.write_packed(buf, _packed_rows(codes.reshape(height, width * planes)))
    return buf.getvalue()


def _packed_rows(codes: np.ndarray) -> Iterator[np.ndarray]:
    """The rows of (H, W * C) uint16 codes as big-endian bytes (uint8 arrays)."""
    for start in range(0, len(codes), ROWS_PER_BLOCK):
        yield from codes[start:start + ROWS_PER_BLOCK].astype(">u2").view(np.uint8)


def write_bytes_atomic(path: Path, blob: bytes) -> str:
    """``blob`` to ``path`` atomically; its sha256."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(blob)
    return hashlib.sha256(blob).hexdigest()


def write_png16(path: Path, values: np.ndarray) -> str:
    """Values in [0, 1] (H, W) or (H, W, 3) as a 16-bit PNG, atomically; its sha256."""
    return write_bytes_atomic(Path(path), encode_png16(png16_codes(values)))


def png16_codes(source: np.ndarray,
                values: Callable[[np.ndarray], np.ndarray] | None = None,
                srgb: bool = False) -> np.ndarray:
    """uint16 codes of ``values(source)`` (in [0, 1]; default ``source`` itself; with
    ``srgb`` the values are linear and coded as ``linear_to_srgb`` codes them),
    computed ``ROWS_PER_BLOCK`` rows at a time: no full-size float temporaries."""
    values = values or (lambda v: v)
    first = np.asarray(values(source[:1]))
    codes = np.empty(source.shape[:1] + first.shape[1:], dtype=np.uint16)
    for start in range(0, len(source), ROWS_PER_BLOCK):
        block = values(source[start:start + ROWS_PER_BLOCK])
        if srgb:
            codes[start:start + ROWS_PER_BLOCK] = srgb_codes16(block)
            continue
        block = np.clip(block, 0.0, 1.0)
        block *= 65535
        codes[start:start + ROWS_PER_BLOCK] = np.round(block, out=block)
    return codes


SRGB32_MARGIN = 0.05  # code units; float32 sRGB codes err by < 0.015 (tests check)


def srgb_codes16(linear: np.ndarray) -> np.ndarray:
    """``round(linear_to_srgb(v) * 65535)`` (float64 of integers), exactly.

    The power goes in float32; where that result lies within ``SRGB32_MARGIN``
    of a rounding boundary (one texel in ten) the float64 formula decides, so
    every code is the float64 one at a fraction of its cost.
    """
    v = np.clip(linear, 0.0, 1.0)
    v32 = v.astype(np.float32)
    s = np.power(v32, np.float32(1 / 2.4))
    s *= np.float32(1.055)
    s -= np.float32(0.055)
    np.copyto(s, v32 * np.float32(12.92), where=v32 <= np.float32(0.0031308))
    np.clip(s, 0, 1, out=s)
    s *= np.float32(65535)
    codes = np.round(s).astype(np.float64)
    near = np.abs(s - np.floor(s) - np.float32(0.5)) < SRGB32_MARGIN
    exact = np.clip(linear_to_srgb(v[near]), 0.0, 1.0) * 65535
    codes[near] = np.round(exact)
    return codes


# -- colour and resampling ----------------------------------------------------------------

def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(v: np.ndarray) -> np.ndarray:
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.0031308, v * 12.92, 1.055 * v ** (1 / 2.4) - 0.055)


def box_downsample(a: np.ndarray, max_size: int | None) -> np.ndarray:
    """Average k x k blocks so that no side exceeds ``max_size`` (partial blocks dropped)."""
    if max_size is None or max(a.shape[:2]) <= max_size:
        return a
    k = -(-max(a.shape[:2]) // int(max_size))
    rows, cols = a.shape[0] // k, a.shape[1] // k
    if rows == 0 or cols == 0:
        raise InputError(f"max_size {max_size} leaves no texels of a {a.shape[:2]} map")
    a = a[:rows * k, :cols * k]
    return a.reshape(rows, k, cols, k, *a.shape[2:]).mean(axis=(1, 3))
