"""File names fanfive can hand to OpenCV."""

from __future__ import annotations


def is_utf8(text: str) -> bool:
    """Whether ``text`` (an argument, a file name) is valid UTF-8. A name the operating system
    gave as undecodable bytes (surrogate escapes) is not, and OpenCV, which takes paths as
    UTF-8, crashes on it: fanfive refuses such names instead."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True
