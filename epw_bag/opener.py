"""Open any bag: :func:`open_bag`, the one entry point of the bag layer's readers.

MCAP storage (a rosbag2 folder, split files, a lone ``.mcap``) is read by
:mod:`~epw_bag.reader`; sqlite3 storage and zstd-compressed bags by
:mod:`~epw_bag.rosbags_source`.  Both give the same :class:`~epw_bag.reader.Bag`.
"""

from __future__ import annotations

import os
from pathlib import Path

from epw_bag.errors import BagError
from epw_bag.reader import Bag, open_mcap_bag, read_metadata
from epw_bag.rosbags_source import open_other_files, open_other_storage
from epw_bag.writer import METADATA_FILE

__all__ = ["open_bag"]


def open_bag(path: str | os.PathLike[str], *, tolerant: bool = False) -> Bag:
    """Open a rosbag2 folder (``metadata.yaml`` v1..v9 plus ``.mcap`` or ``.db3`` files, or
    only such files), a lone ``.mcap``/``.db3`` file or a zstd-compressed one.

    Strict by default: a missing, empty, truncated or corrupt file raises :class:`BagError`.
    ``tolerant=True`` reads what is readable instead and lists what it skipped in
    ``Bag.problems``."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag folder or file")
    bag = open_mcap_bag(p, tolerant=tolerant)
    if bag is not None:
        return bag
    meta_path = p / METADATA_FILE
    if p.is_dir() and meta_path.is_file():  # sqlite3, compression, or a clear error
        return open_other_storage(p, read_metadata(meta_path), tolerant)
    if p.is_dir() and not any(p.glob("*.db3")):
        raise BagError(f"{p}: not a bag (no {METADATA_FILE} and no .mcap files)")
    return open_other_files(p, tolerant)  # .db3, .mcap.zstd, .db3.zstd, or a clear error
