"""Camera frames inside a run log (schema version 2 of :mod:`graphnav.logs.runlog`).

``DIR/camera_images.zip`` holds one entry per stored frame, ``frame_<index:06d>.png``
(8-bit grey, lossless) or ``.jpg`` (lossy), ``index`` being the camera tick of the
``camera`` stream row; entries are stored uncompressed with a fixed date, in the order
written, so the same frames give the same bytes. ``meta.json`` describes the archive
under ``extra.images``: ``{"file", "encoding": "png" | "jpeg", "count", "every"}``
(every K-th camera tick stored). A version-1 log has no archive: :func:`open_images`
returns None and a replay feeds its stored vision samples instead. :class:`ImageWriter`
writes frames one by one as they come, so a long run does not keep them in memory.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

__all__ = [
    "ENCODINGS",
    "IMAGES_FILE",
    "ImageArchive",
    "ImageArchiveError",
    "ImageWriter",
    "decode_image",
    "encode_image",
    "entry_name",
    "open_images",
]

IMAGES_FILE = "camera_images.zip"
ENCODINGS = {"png": ".png", "jpeg": ".jpg"}
_FIXED_DATE = (1980, 1, 1, 0, 0, 0)


class ImageArchiveError(ValueError):
    """A camera-image archive that cannot be read or written, naming the file."""


def entry_name(index: int, encoding: str) -> str:
    """Archive entry of camera tick ``index``: ``frame_000123.png``."""
    return f"frame_{int(index):06d}{ENCODINGS[encoding]}"


def encode_image(image: np.ndarray, encoding: str, jpeg_quality: int = 95) -> bytes:
    """Encoded bytes of an 8-bit image (PNG lossless, or JPEG at ``jpeg_quality``)."""
    if encoding not in ENCODINGS:
        raise ImageArchiveError(f"image encoding {encoding!r}: expected one of {sorted(ENCODINGS)}")
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or img.size == 0:
        raise ImageArchiveError(
            f"image: expected a non-empty uint8 (H, W) or (H, W, C) array, got "
            f"{img.dtype} {img.shape}"
        )
    if encoding == "png":
        ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise ImageArchiveError(f"image: OpenCV could not encode a {img.shape} image")
    return buf.tobytes()


def decode_image(data: bytes, what: str = "image") -> np.ndarray:
    """8-bit image (grayscale stays (H, W)) from PNG or JPEG bytes."""
    arr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise ImageArchiveError(f"{what}: not a decodable PNG/JPEG image")
    return arr


class ImageWriter:
    """Appends encoded frames to ``DIR/camera_images.zip`` as they come."""

    def __init__(
        self, run_dir: str | Path, encoding: str = "png", every: int = 1, jpeg_quality: int = 95
    ) -> None:
        if encoding not in ENCODINGS:
            raise ImageArchiveError(
                f"image encoding {encoding!r}: expected one of {sorted(ENCODINGS)}"
            )
        if every < 1:
            raise ImageArchiveError(f"images every: must be >= 1, got {every}")
        self.path = Path(run_dir) / IMAGES_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.encoding = encoding
        self.every = int(every)
        self.jpeg_quality = jpeg_quality
        self.count = 0
        self._zf: zipfile.ZipFile | None = zipfile.ZipFile(self.path, "w", zipfile.ZIP_STORED)

    def wants(self, index: int) -> bool:
        """Whether camera tick ``index`` is stored (every K-th)."""
        return int(index) % self.every == 0

    def add(self, index: int, image: np.ndarray) -> None:
        """Store one frame (already-encoded bytes may be passed via :meth:`add_encoded`)."""
        self.add_encoded(index, encode_image(image, self.encoding, self.jpeg_quality))

    def add_encoded(self, index: int, data: bytes) -> None:
        """Store one frame given as bytes in this writer's encoding."""
        if self._zf is None:
            raise ImageArchiveError(f"{self.path}: already closed")
        info = zipfile.ZipInfo(entry_name(index, self.encoding), date_time=_FIXED_DATE)
        info.external_attr = 0o644 << 16
        self._zf.writestr(info, data)
        self.count += 1

    def meta(self) -> dict:
        """The ``extra.images`` entry of meta.json."""
        return {
            "file": IMAGES_FILE,
            "encoding": self.encoding,
            "count": self.count,
            "every": self.every,
        }

    def close(self) -> dict:
        """Finish the archive; return :meth:`meta`."""
        if self._zf is not None:
            self._zf.close()
            self._zf = None
        return self.meta()


class ImageArchive:
    """Read access to a run log's frames by camera tick index."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._zf = zipfile.ZipFile(self.path, "r")
        except (OSError, zipfile.BadZipFile) as exc:
            raise ImageArchiveError(f"{self.path}: not a readable image archive: {exc}") from None
        self._names: dict[int, str] = {}
        for name in self._zf.namelist():
            stem = Path(name).stem
            if not stem.startswith("frame_"):
                raise ImageArchiveError(f"{self.path}: unexpected entry {name!r}")
            try:
                self._names[int(stem[len("frame_") :])] = name
            except ValueError:
                raise ImageArchiveError(f"{self.path}: unexpected entry {name!r}") from None

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, index: int) -> bool:
        return int(index) in self._names

    @property
    def indices(self) -> list[int]:
        """Stored camera ticks, ascending."""
        return sorted(self._names)

    def encoded(self, index: int) -> tuple[bytes, str]:
        """(bytes, encoding) of one frame, without decoding."""
        name = self._names[int(index)]
        return self._zf.read(name), ("png" if name.endswith(".png") else "jpeg")

    def get(self, index: int) -> np.ndarray:
        """The decoded frame of camera tick ``index`` (KeyError when not stored)."""
        data, _ = self.encoded(index)
        return decode_image(data, f"{self.path}:{self._names[int(index)]}")

    def items(self) -> Iterator[tuple[int, np.ndarray]]:
        """(index, image) in index order."""
        for i in self.indices:
            yield i, self.get(i)

    def close(self) -> None:
        self._zf.close()

    def __enter__(self) -> ImageArchive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_images(run_dir: str | Path) -> ImageArchive | None:
    """The run log's image archive, or None (a version-1 log, or no frames stored)."""
    p = Path(run_dir) / IMAGES_FILE
    return ImageArchive(p) if p.is_file() else None
