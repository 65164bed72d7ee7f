"""Arrays copied into memory the kernel may back with huge pages (Linux's transparent
huge pages, 2 MiB), for the catalog's grids.

A solve of a frame fresh from a camera reads a few hundred lines of a grid's arrays at
places all over them. With 4 KiB pages each of those lines first costs a walk of the
page tables, itself cold; with 2 MiB pages a few hundred such walks become a few.
numpy asks for huge pages for its own arrays of 4 MiB or more; the grids' arrays are
made smaller, or by numba, which does not. :func:`huge_page_copies` copies them into
one anonymous mapping advised ``MADV_HUGEPAGE`` (where the system has it; plain copies
elsewhere). The copies are ordinary writeable numpy arrays whose base is the mapping.

>>> import numpy as np
>>> a, b = huge_page_copies((np.arange(5), np.ones((2, 3))))
>>> a.tolist(), b.shape, b.flags.c_contiguous
([0, 1, 2, 3, 4], (2, 3), True)
"""

import mmap

import numpy as np

HUGE_PAGE = 2 << 20
"""The huge page size the mapping is aligned to and rounded up to."""

ALIGN = 64
"""Each copy starts on a cache line."""

SMALL = 1 << 16
"""Arrays smaller than this in all are copied plainly (a huge page would hold little)."""


def huge_page_copies(arrays) -> tuple:
    """C-contiguous copies of ``arrays`` in one mapping advised for huge pages (one
    mapping, so that small arrays share the pages of large ones), in their order."""
    arrays = [np.ascontiguousarray(a) for a in arrays]
    sizes = [-(-a.nbytes // ALIGN) * ALIGN for a in arrays]
    total = sum(sizes) + HUGE_PAGE  # room to start on a huge page's boundary
    advice = getattr(mmap, "MADV_HUGEPAGE", None)
    if advice is None or not hasattr(mmap, "MAP_ANONYMOUS") or total < HUGE_PAGE + SMALL:
        return tuple(a.copy() for a in arrays)
    total = -(-total // HUGE_PAGE) * HUGE_PAGE
    # Private: a shared anonymous mapping is shared memory, which takes huge pages only
    # where the system's shmem setting allows.
    mapping = mmap.mmap(-1, total, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    try:
        mapping.madvise(advice)
    except OSError:  # refused (THP off): ordinary pages, still one mapping
        pass
    buffer = np.frombuffer(mapping, dtype=np.uint8)
    offset = (-buffer.ctypes.data) % HUGE_PAGE
    copies = []
    for array, size in zip(arrays, sizes, strict=True):
        view = buffer[offset:offset + array.nbytes].view(array.dtype).reshape(array.shape)
        view[...] = array
        copies.append(view)
        offset += size
    return tuple(copies)
