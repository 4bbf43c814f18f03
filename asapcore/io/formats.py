"""The one list of photo formats: what Rephoto reads, what it writes, and by which file endings.

The readers recognise a file by its first bytes, never by its name; the endings below are what
the open dialogs offer and what the writers accept.  The CLI, the output guard, the open, save
and export dialogs all read these tuples, so a format is added (or dropped) here and nowhere
else.  ``tests/test_formats.py`` writes and reads back a file of every ending offered.

>>> READ_SUFFIXES[:4]
('.jpg', '.jpeg', '.png', '.tif')
>>> write_format("out.TIFF")
'tiff'
"""
from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = [
    "Format",
    "FORMATS",
    "READ_FORMATS",
    "READ_SUFFIXES",
    "WRITE_SUFFIXES",
    "WRITE_FORMATS",
    "read_format_names",
    "write_format",
    "holds_alpha",
    "holds_16_bit",
    "name_filter",
]


@dataclass(frozen=True)
class Format:
    """A photo format and what it can hold.

    Attributes
    ----------
    name : the readers' and writers' name for it ("jpeg", "png", "tiff", "pnm").
    label : its name for people ("JPEG").
    suffixes : file endings, lower case with the dot; the first is the one to propose.
    writable : Rephoto writes it (PNM is read only: the sample data sets use it).
    alpha : it can hold a transparency channel.
    depth16 : it can hold 16 bits per channel.
    """

    name: str
    label: str
    suffixes: tuple[str, ...]
    writable: bool
    alpha: bool
    depth16: bool


#: every format, in the order the dialogs list them
FORMATS: tuple[Format, ...] = (
    Format("jpeg", "JPEG", (".jpg", ".jpeg"), True, False, False),
    Format("png", "PNG", (".png",), True, True, True),
    Format("tiff", "TIFF", (".tif", ".tiff"), True, True, True),
    Format("pnm", "PNM", (".ppm", ".pgm", ".pbm", ".pnm"), False, False, True),
)

_BY_NAME = {f.name: f for f in FORMATS}

#: formats the readers understand (recognised by content)
READ_FORMATS: tuple[str, ...] = tuple(f.name for f in FORMATS)
#: file endings the open dialogs offer
READ_SUFFIXES: tuple[str, ...] = tuple(s for f in FORMATS for s in f.suffixes)
#: writable formats, in the order the export dialog lists them (PNG first: lossless, alpha, 16 bit)
WRITE_FORMATS: tuple[Format, ...] = tuple(sorted((f for f in FORMATS if f.writable),
                                                 key=lambda f: ("png", "tiff", "jpeg").index(f.name)))
#: file ending -> writable format name, in the order messages list them
WRITE_SUFFIXES: dict[str, str] = {s: f.name for n in ("png", "jpeg", "tiff") for f in FORMATS if f.name == n
                                  for s in f.suffixes}


def read_format_names() -> str:
    """'JPEG, PNG, TIFF or PNM', for messages."""
    labels = [f.label for f in FORMATS]
    return ", ".join(labels[:-1]) + " or " + labels[-1]


def write_format(path: os.PathLike | str) -> str | None:
    """The format a file name asks to be written in (by its ending), or None."""
    return WRITE_SUFFIXES.get(os.path.splitext(os.fspath(path))[1].lower())


def holds_alpha(fmt: str) -> bool:
    """Whether format ``fmt`` can store a transparency channel."""
    return _BY_NAME[fmt].alpha


def holds_16_bit(fmt: str) -> bool:
    """Whether format ``fmt`` can store 16 bits per channel."""
    return _BY_NAME[fmt].depth16


def name_filter(kind: str = "read") -> str:
    """A Qt name filter of the endings to ``read`` (all photos) or ``write``, e.g.
    ``'Photos (*.jpg *.jpeg ...)'``.  Plain text, so that the core stays Qt-free."""
    if kind == "read":
        return "Photos (" + " ".join(f"*{s}" for s in READ_SUFFIXES) + ")"
    if kind == "write":
        return "Images (" + " ".join(f"*{s}" for f in WRITE_FORMATS for s in f.suffixes) + ")"
    raise ValueError(f"kind must be 'read' or 'write', got {kind!r}")
