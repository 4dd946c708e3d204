"""The socketcand wire format both ends of the rig's hub speak: `< … >` elements cut from a TCP byte stream."""
from __future__ import annotations


def take_elements(buffer: bytearray, limit: int) -> tuple[list[list[bytes]], bool]:
    """Remove every complete `< … >` element from the front of `buffer` and return their tokens, in order. An
    unterminated rest stays for the next read, unless it has grown past `limit` bytes: then it is thrown away and
    the second value is True (the peer is sending garbage)."""
    elements: list[list[bytes]] = []
    find = buffer.find
    pos = 0
    while True:
        start = find(b"<", pos)
        if start < 0:
            pos = len(buffer)
            break
        end = find(b">", start + 1)
        if end < 0:                 # the rest arrives with a later read
            pos = start
            break
        elements.append(bytes(buffer[start + 1:end]).split())
        pos = end + 1
    if pos:
        del buffer[:pos]
    if len(buffer) > limit:
        buffer.clear()
        return elements, True
    return elements, False
