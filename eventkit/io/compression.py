"""Compression of the datasets eventkit writes: the names ``--compression`` takes, and what
h5py is told for each (Blosc through hdf5plugin, gzip, none)."""

from __future__ import annotations

from typing import Any

import hdf5plugin
import numpy as np

from eventkit.errors import EventkitError

COMPRESSIONS = ("blosc", "blosc-lz4", "blosc-zstd", "gzip", "none")

BLOSC_CODECS = {"blosc": ("blosclz", 5), "blosc-lz4": ("lz4", 5), "blosc-zstd": ("zstd", 3)}
"""Codec and level inside Blosc of each Blosc compression name. The default, ``blosc``
(Blosc's own codec, BloscLZ), decompresses event columns a quarter faster than the LZ4 that
eventkit 0.1.0 wrote and compresses as well or better (docs/format.md, "Compression")."""


DEFAULT_COMPRESSION = "blosc"
"""The compression every eventkit writer (recordings, replays, ``eventkit convert``) uses
unless told otherwise (docs/format.md, "Compression")."""


def compression_kwargs(name: str, dtype=None) -> dict[str, Any]:
    """h5py dataset keyword arguments for a compression name of :data:`COMPRESSIONS`.

    Blosc shuffles bytes for values of several bytes, bits for one-byte values (``dtype``,
    e.g. polarities: byte shuffle does nothing there, bit shuffle stores 0/1 in about a bit).
    """
    shuffle = (hdf5plugin.Blosc.BITSHUFFLE if dtype is not None and np.dtype(dtype).itemsize == 1
               else hdf5plugin.Blosc.SHUFFLE)
    if name in BLOSC_CODECS:
        cname, clevel = BLOSC_CODECS[name]
        return dict(hdf5plugin.Blosc(cname=cname, clevel=clevel, shuffle=shuffle))
    if name == "gzip":
        return {"compression": "gzip", "compression_opts": 4, "shuffle": True}
    if name == "none":
        return {}
    raise EventkitError(f"compression {name!r} unknown; choose one of {', '.join(COMPRESSIONS)}")
