"""Ice-ice contact candidates: device buffers and the finders behind `contact.detection`."""

from .candidates import (BruteForceFinder, CandidateFinder, ContactCandidates, HashGridFinder, allocate_candidates,
                         make_finder)

__all__ = ["BruteForceFinder", "CandidateFinder", "ContactCandidates", "HashGridFinder", "allocate_candidates",
           "make_finder"]
