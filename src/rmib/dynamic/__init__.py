"""Ice-ice contact candidates: device buffers and the finders behind `contact.detection`."""

from .candidates import (BruteForceFinder, CandidateFinder, ContactCandidates, HashGridFinder, allocate_candidates,
                         make_finder)

__all__ = ["BruteForceFinder", "CandidateFinder", "ContactCandidates", "DelaunayFinder", "HashGridFinder",
           "allocate_candidates", "make_finder"]


def __getattr__(name):  # the Delaunay finder is imported on first use (backends load lazily anyway)
    if name == "DelaunayFinder":
        from .delaunay import DelaunayFinder

        return DelaunayFinder
    raise AttributeError(name)
